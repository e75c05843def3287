"""The results as Markdown: the family's Tables 2-4, long rollouts and claims (``to_markdown``,
``markdown_sections``), a regime study's table and claims (``kl_table``, ``study_markdown``),
each a mean with its 95 % interval beside the paper's numbers."""

from __future__ import annotations

import matplotlib.pyplot as plt
from IPython.display import Markdown, display

from .claims import STUDIES
from .paper import PAPER, PREFIXES
from .plots import plot_kl_study
from .spec import display_name, paper_row, stored_config


def _f(v, nd=3):
    if v is None:
        return "–"
    if isinstance(v, float) and (abs(v) >= 1e6 or (0 < abs(v) < 10 ** -nd)):
        return f"{v:.2e}"
    return f"{v:.{nd}f}"


def _ci(e: dict | None, nd: int = 3, scale: float = 1.0) -> str:
    """'mean [lo, hi]' of an estimate."""
    if e is None:
        return "–"
    if e["lo"] == e["hi"] == e["mean"]:
        return _f(e["mean"] * scale, nd)
    return f"{_f(e['mean'] * scale, nd)} [{_f(e['lo'] * scale, nd)}, {_f(e['hi'] * scale, nd)}]"


def _decay(tc: dict) -> str:
    """Where the cosine schedule ends: "1/10" of lr, or lr_final itself (older files: lr / 10)."""
    lr_final = tc.get("lr_final", tc["lr"] / 10)
    return "1/10" if lr_final == tc["lr"] / 10 else f"{lr_final:g}"


def to_markdown(results: dict) -> str:
    """Tables 2-4 and the long rollouts, means with 95 % intervals beside the paper's numbers,
    and the claims with their verdicts."""
    cfg = stored_config(results)
    tc = cfg["train"]
    models = results["models"]
    data = results["data"]
    v = results["versions"]
    tst = data["test"]
    cats = {c: tst["categories"].count(c) for c in dict.fromkeys(tst["categories"])}
    L = [f"# Experiments ({cfg['name']})", "",
         f"Command: `{results['command']}`  ",
         f"Training seeds {', '.join(map(str, cfg['seeds']))} for every learned model; "
         f"evaluation seed {cfg['eval_seed']}. "
         f"Versions: python {v['python']}, torch {v['torch']}, numpy {v['numpy']}, lab {v['lab']} "
         f"(commit {str(v['git_commit'])[:10]}).  ",
         f"Data: the CMU corpus's training subjects ({data['train']['clips']} clips, {data['train']['minutes']:g} min, "
         f"+ mirrored); test: {len(tst['clips'])} clips of the held-out test subjects {sorted(set(tst['subjects']))}, "
         f"the first {tst['frames']} frames ({cfg['clip_s']:g} s) of each, "
         f"at most {cfg['clips_per_category']} per activity ("
         + ", ".join(f"{c} {k}" for c, k in cats.items()) + f"), {tc['fps']:g} fps.  ",
         f"Training: {tc['steps']} Adam steps, batch {tc['batch_size']} × {tc['seq_len']} frames, lr {tc['lr']:g} "
         f"(cosine to {_decay(tc)}), λ_ts = 5, λ_KL = 1, λ_vp = {tc['lambda_vp']:g}, "
         f"{cfg['threads']} torch thread(s) per model, "
         f"{cfg['workers']} at a time. Total time {results['timings_s']['total']:.0f} s.", "",
         "Every figure: mean over seeds and test clips, and in brackets its 95 % bootstrap interval (seeds and clips "
         "resampled, `lab.intervals`). The trivial rows are deterministic and untrained: their intervals are over "
         "clips only. Paper: AMASS, models trained on ACCAD, tested on HumanEva; the scales differ by orders of "
         "magnitude in data and compute: compare the *orderings*, not the values.", ""]
    S = lambda n, k: models[n]["summary"].get(k)  # noqa: E731

    L += ["## Table 2: representation power (teacher-forced, test clips)", "",
          f"e_rec = mean|T̂−T| + mean|Θ̂−Θ|, e_trec the same on frame differences (raw units, per element). −log P = the "
          f"training loss without L_vp, with each model's own KL term (Ψ(KL) or KL; S: KL to its learned prior, *), "
          f"nats per {tc['seq_len']}-frame window, L1 in step units; a deterministic row's is its reconstruction "
          "term alone (†). KL = the plain KL of the posterior, nats per window. AU = fraction of active latent units "
          "(posterior-mean variance > 0.01), one figure per seed.", "",
          "| model | e_rec | e_trec | −log P | KL | AU | paper e_rec | paper e_trec | paper −log P |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    p2 = PAPER["table2"]["H"]
    for n, r in models.items():
        pk = paper_row(n)
        pv = p2.get(pk) if pk else None
        mark = "*" if n == "S" else ("†" if r["class"] == "Extrapolator" or n == "Q" else "")
        L.append(f"| {display_name(n)} | {_ci(S(n, 'e_rec'))} | {_ci(S(n, 'e_trec'))} | "
                 f"{_ci(S(n, 'neg_log_p'), 0)}{mark} | "
                 f"{_ci(S(n, 'kl'), 1) if S(n, 'active_fraction') else '–'} | {_ci(S(n, 'active_fraction'), 2)} | "
                 + (" | ".join(_f(x) + ("*" if i == 2 and x is not None and n == "S" else "") for i, x in enumerate(pv))
                    if pv else "– | – | –") + " |")

    L += ["", "## Table 3: motion frequency, PSER and PSKLD (×10⁻³) from the 1-frame, 10 % and 50 % prefixes", "",
          "PSER = spectral entropy ratio − 1 (0 best), PSKLD = KL(generated ‖ real) per feature (the reverse direction "
          "is in the JSON), spectra of the 135-D features, DC included (MotionGAN's `compute_ent_metrics`).", "",
          "| model | PSER 1-frame | PSER 10 % | PSER 50 % | PSKLD 1-frame | PSKLD 10 % | PSKLD 50 % "
          "| paper PSER / PSKLD (1-frame, 10 %, 50 %) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    p3 = PAPER["table3"]["H"]
    for n in models:
        pv = p3.get(paper_row(n) or "")
        paper = "; ".join(f"{x['pser']:.2f} / {x['pskld_1e3']:.2f}" for x in pv) if pv else "–"
        cells = [_ci(S(n, f'pser@{p}'), 2) for p in PREFIXES] + [_ci(S(n, f'pskld@{p}'), 0, 1e3) for p in PREFIXES]
        L.append(f"| {display_name(n)} | " + " | ".join(cells) + f" | {paper} |")

    L += ["", f"## Table 4: diversity (std of {cfg['n_samples']} samples from the same prefix) "
              "and APD (joint positions, m)", "",
          "| model | std 1-frame | std 10 % | std 50 % | APD 1-frame | APD 10 % | APD 50 % "
          "| paper std (1-frame, 10 %, 50 %) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    p4 = PAPER["table4"]["H"]
    for n in models:
        pv = p4.get(paper_row(n) or "")
        L.append(f"| {display_name(n)} | " + " | ".join([_ci(S(n, f'diversity@{p}')) for p in PREFIXES]
                                                 + [_ci(S(n, f'apd_m@{p}')) for p in PREFIXES])
                 + f" | {', '.join(f'{x:g}' for x in pv) if pv else '–'} |")

    L += ["", f"## Beyond the paper: {cfg['long_s']:g}-second rollouts from the first frame of "
              f"{len(tst['long_clips'])} test clips", "",
          "`lab.eval.plausibility.assess` on each rollout in the world (the models' raw output, no gravity): "
          "plausible = every calibrated measure that applies passes. Then the fraction of rollouts passing four of "
          "the measures, and the measures failed most often (rollouts of every seed).", "",
          "| model | plausible | ground contact | skating | jitter | nearest pose | failed most often "
          "| train (s) | eval (s) | long (s) |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for n, r in models.items():
        counts: dict[str, int] = {}
        for seed_failed in r["failed_long"]:
            for f in seed_failed:
                for name in f:
                    counts[name] = counts.get(name, 0) + 1
        top = ", ".join(f"{k} ({c})" for k, c in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[:3]) or "none"
        tm = results["timings_s"][n]
        L.append(f"| {display_name(n)} | {_ci(S(n, 'plausible'), 2)} | "
                 + " | ".join(_ci(S(n, f"pass:{k}"), 2)
                              for k in ("ground_contact", "skating", "jitter", "nearest_pose"))
                 + f" | {top} | {tm['train']:.0f} | {tm['eval']:.0f} | {tm['long']:.0f} |")

    L += ["", "## The paper's claims, judged from the intervals", ""] + _claims_markdown(results["claims"])
    return "\n".join(L)


def _claims_markdown(claims: list[dict]) -> list[str]:
    L = ["A pair is *reproduced* when the 95 % interval of the difference lies on the claimed side of 0, "
         "*contradicted* when it lies on the other side, *undecided* when it contains 0; a claim is *mixed* when its "
         "pairs disagree.", ""]
    for c in claims:
        ev = "; ".join(f"{display_name(p['a'])} − {display_name(p['b'])} = {_ci(p['diff'], 3)} ({p['verdict']})"
                       if "diff" in p else f"{display_name(p['a'])} vs {display_name(p['b'])}: not tested"
                       for p in c["pairs"])
        L.append(f"- {c['claim']} ({c['where']}; {c['figure']}, {c['better']} is the claim): **{c['verdict']}**. {ev}.")
    return L + [""]


def kl_table(results: dict) -> str:
    """The KL study's Markdown table: one row per regime, means with 95 % intervals."""
    L = [
         "| regime | KL (nats / window) | Ψ′ | active units | −log P | e_rec | diversity | abs(PSER) |",
         "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r, row in results["models"].items():
        S = row["summary"]
        grad = S["psi_grad_sequence" if results["regimes"][r]["reduction"] == "sum" else "psi_grad_element"]
        L.append(f"| {row['description']} | {_ci(S['kl'], 1)} | {_ci(grad, 3)} | {_ci(S.get('active_fraction'), 2)} | "
                 f"{_ci(S['neg_log_p'], 0 if results['regimes'][r]['reduction'] == 'sum' else 3)} | "
                 f"{_ci(S['e_rec'])} | {_ci(S['diversity'], 4)} | {_ci(S['abs_pser'], 2)} |")
    return "\n".join(L)


def study_markdown(results: dict) -> str:
    """A regime study (the KL study, or the VQ study) as Markdown: one row per regime, means
    with 95 % intervals, and the study's claims judged regime by regime."""
    cfg = stored_config(results)
    tc = cfg["train"]
    part = results.get("study", "kl")
    title = STUDIES[part].title
    suffix = "" if cfg["name"] == "full" else "_" + cfg["name"]
    L = [f"# {title} ({cfg['name']})", "",
         f"Command: `{results['command']}`  ",
         f"Model: {display_name(results['model'])} at the widths of the family, {tc['steps']} Adam steps, "
         f"λ_vp = {tc['lambda_vp']:g}, training seeds {', '.join(map(str, cfg['seeds']))}; "
         f"the test clips of `experiments{suffix}.md`. Total time {results['timings_s']['total']:.0f} s.", "",
         "Ψ′ = the factor Ψ puts on the KL's gradient, at the KL Ψ is applied to (per window and stream for Eq. 7, "
         "per element for the later code's variant): 1 means Ψ(KL) and the KL train alike. KL = the plain KL, nats per "
         f"{tc['seq_len']}-frame window. −log P with the row's own KL term (per window for Eq. 7, per element for the "
         "per-element rows: compare within a regime). Diversity: std of the samples, over the 3 prefixes.", "",
         ] + kl_table(results).split("\n")
    heading = "The claims about Ψ, regime by regime" if part == "kl" else \
        "The claims about a weaker KL term, each against the paper's recipe (Ψ per window, λ_KL = 1)"
    L += ["", f"## {heading}", ""] + _claims_markdown(results["claims"])
    return "\n".join(L)


def show_study(study: dict) -> None:
    """Notebook 07's view of a stored regime study: the command, commit and time that made it,
    its table, its plot (``plot_kl_study``) and each claim's verdict pair by pair."""

    print(f"{study['command']} | commit {str(study['versions']['git_commit'])[:10]} | "
          f"{study['timings_s']['total'] / 60:.0f} min")
    display(Markdown(kl_table(study)))
    plot_kl_study(study)
    plt.show()
    for c in study["claims"]:
        print(f"- [{c['verdict']}] {c['claim']}:",
              "; ".join(f"{p['a']} vs {p['b']} {p['verdict']}" for p in c["pairs"]))


def markdown_sections(results: dict) -> dict[str, str]:
    """``to_markdown`` split at its "## " headings: {"header", "Table 2", "Table 3", "Table 4",
    "Beyond the paper", "claims"} -> Markdown text, for showing one table at a time."""
    parts = to_markdown(results).split("\n## ")
    out = {"header": parts[0]}
    for p in parts[1:]:
        title = p.split("\n", 1)[0]
        key = next((k for k in ("Table 2", "Table 3", "Table 4", "Beyond the paper") if title.startswith(k)), "claims")
        out[key] = "## " + p
    return out

