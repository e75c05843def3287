"""The paper's experiments (Sec. 4.3-4.4) on the CMU corpus, with seeds, intervals and trivial rows.

``python -m lab experiments`` trains the model family (``MODEL_NAMES``) on the corpus's training
subjects (``lab.data.load_corpus("train")``, mirrored), each from ``ExperimentConfig.seeds``
(3 training seeds), scores the three trivial predictors (``lab.models.extrapolate``:
zero velocity, constant velocity, a line through the last frames) beside them, and evaluates
everything on the same clips of the held-out **test subjects**:

- test clips (``test_set``): every test clip at least ``clip_s`` seconds long, cropped to its
  first ``clip_s`` seconds, at most ``clips_per_category`` per activity (evenly spaced), each in
  its canonical frame at its first frame;
- Table 2 (representation power, Sec. 4.3): teacher-forced ``e_rec``, ``e_trec`` (the paper's
  per-element figures, raw units) and ``-log P`` as the paper defines it, the training loss
  without the VPoser term, *with the KL term the model was trained with* (Psi of each window's
  KL for the C-models and VQ, the plain KL for the standard-KL C-model, STCN's KL to its learned
  prior for S): nats per window of ``seq_len`` frames, L1 in step units (``lab.losses``), each
  test clip cut into such windows. A deterministic predictor (Q, the trivial rows) has a
  point-mass latent: its -log P is its reconstruction term. Active latent units (Burda et al.)
  of each seed's posterior means over all test windows;
- Table 3 (motion frequency, Sec. 4.4.1): from the first frame, the first 10 % and the first
  50 % of each test clip (``lab.eval.metrics.prefix_frames``), ``n_samples`` continuations to the
  clip's length; PSER / PSKLD (both directions) of each against the real rest, 135-D features;
- Table 4 (diversity, Sec. 4.4.2): std across the samples (features), APD (joints, metres);
- beyond the paper: ``long_s`` seconds (10 minutes) from the first frame of ``long_clips`` test
  clips (one per activity first), judged by ``lab.eval.plausibility.assess`` (every calibrated
  measure; "plausible" = all pass), the models' raw output (no gravity).

Every figure is a (seeds x clips) matrix; ``lab.intervals`` gives its mean and a 95 % two-level
bootstrap interval, and judges each of the paper's claims (``CLAIMS``) from the interval of the
difference: reproduced, contradicted or undecided.

The results (JSON + Markdown, with the command, seeds, versions and timings) go to
``results/experiments{_quick}.{json,md}``; ``results/rollouts{_quick}.npz`` keeps the first
``keep_s`` seconds of seed 0's long rollouts (world frame) and its continuations of one dance
clip (for notebook 07). Two regime studies train one model under several KL terms
(``STUDIES``, ``--part kl`` / ``vq``): the paper's model where Ψ and the KL can differ
(``kl_study``), and VQ-αRes, whose posterior collapses under the paper's recipe, under weaker
KL terms (``vq_study``).

Scale. The stored run is CPU-sized (``FAMILY_TRAIN``, and the widths ``C_MODEL``, ``Q_MODEL``,
``S_MODEL``: one torch thread per model, two models at a time; each part records its times in
its results). The paper's scale (GRU width 1000, noise 32, AMASS ACCAD/CMU, many epochs) is
documented in ``PAPER_SCALE`` and not run here.

The package, one job a module: ``spec`` (the rows, the regimes, ``ExperimentConfig``,
``build_model``), ``paper`` (the paper's numbers), ``evaluate`` (the test set and every figure of
one model), ``claims``, ``run`` (the process pool, the results files), ``report`` (Markdown),
``plots``, ``cli``.
"""

from .claims import CLAIMS, KL_CLAIMS, STUDIES, VQ_CLAIMS, Study, check_claims, claims_against_study
from .cli import add_arguments, main, run_from_args
from .evaluate import (
    SAMPLE_CATEGORY,
    TestSet,
    evaluate,
    evaluate_generation,
    evaluate_long,
    evaluate_representation,
    figure_values,
    summarize,
    test_features,
    test_set,
    test_windows,
)
from .paper import PAPER, PAPER_SCALE, PREFIXES
from .plots import (
    mean_spectrum,
    plot_claims,
    plot_comparison,
    plot_kl_study,
    plot_plausibility,
    plot_samples,
    plot_spectra,
)
from .report import kl_table, markdown_sections, show_study, study_markdown, to_markdown
from .run import (
    RESULTS_DIR,
    load_kl_study,
    load_results,
    load_rollouts,
    load_study,
    prepared_data,
    read_results,
    run,
    versions,
)
from .spec import (
    BASELINE_NAMES,
    C_MODEL,
    FAMILY_TRAIN,
    KL_REGIMES,
    KL_STUDY_MODEL,
    MODEL_NAMES,
    MODELS,
    PARTS,
    Q_MODEL,
    REGIME_NAMES,
    REGIMES,
    S_MODEL,
    VQ_REGIMES,
    VQ_STUDY_MODEL,
    ExperimentConfig,
    ModelSpec,
    build_model,
    display_name,
    paper_row,
    stored_config,
)

__all__ = [
    "ExperimentConfig", "ModelSpec", "MODELS", "MODEL_NAMES", "BASELINE_NAMES", "FAMILY_TRAIN", "C_MODEL", "Q_MODEL",
    "S_MODEL", "CLAIMS", "PAPER", "PAPER_SCALE", "PREFIXES", "TestSet", "SAMPLE_CATEGORY",
    "build_model", "display_name", "paper_row", "stored_config", "test_set", "test_windows", "test_features",
    "evaluate", "evaluate_representation", "evaluate_generation", "evaluate_long", "figure_values", "summarize",
    "run", "prepared_data", "versions", "RESULTS_DIR", "read_results", "load_results", "load_rollouts", "load_kl_study",
    "load_study", "check_claims", "claims_against_study", "KL_REGIMES", "KL_CLAIMS", "VQ_REGIMES", "VQ_CLAIMS",
    "REGIMES", "REGIME_NAMES", "KL_STUDY_MODEL", "VQ_STUDY_MODEL", "PARTS", "STUDIES", "Study",
    "to_markdown", "markdown_sections", "study_markdown", "kl_table", "show_study",
    "mean_spectrum", "plot_comparison", "plot_spectra", "plot_samples", "plot_plausibility", "plot_claims",
    "plot_kl_study", "add_arguments", "run_from_args", "main",
]
