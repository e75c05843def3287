"""Perpetual Motion Lab: a small, readable library behind the teaching notebooks.

Implements and explains *Perpetual Motion: Generating Unbounded Human Motion*
(Zhang, Black, Tang, 2020). Submodules are imported on demand, so ``import lab`` is cheap.

The library is built in layers, bottom first (``LAYERS``). A module imports only from its own
layer and the layers below it (``tests/meta/test_layers.py`` reads every import and checks it):

    base       lab.utils, lab.intervals              atomic writes, seeding, argparse values, intervals
    geometry   lab.geometry                          rotations (6D = first two columns), the SMPL
                                                     skeleton and its forward kinematics
    motion     lab.motion                            ``Motion`` and the 135-D features, the canonical
                                                     frame (lab.motion.canonical), the representation
                                                     choices (lab.motion.features), gravity
    viz        lab.viz                               colours, matplotlib figures, the 3D player
    data       lab.io, lab.data                      AMASS/BVH/FBX/DeepMimic readers, the corpus,
                                                     the shipped samples, prepared collections
    models     lab.models                            the two-stream VRNN, baselines, the pose prior,
                                                     the fused step and the compiled generation loop
    losses     lab.losses                            the training terms; lab.losses.kl: KL and Ψ
    generate   lab.generate                          rollouts from a seed clip (perpetual motion)
    train      lab.train, lab.distributed            the training loop (one process or DDP)
    eval       lab.eval                              metrics, plausibility and its calibration,
                                                     long-rollout statistics, the benchmark's
                                                     targets, the blinded naturalness study
    runs       lab.runs, lab.pretrained              the paper's experiments, the ablations, the
                                                     shipped model's recipe
    lessons    lab.lessons                           toy models, rotation regression, diagrams
    apps       lab.apps                              the notebooks' widgets
    course     lab.exercises, lab.notebooks,         exercise checks, notebook sync and execution,
               lab.student, lab.setup_check,         the student edition, the set-up check, the
               lab.site, lab.pytest_plugin           course site, nbval's failure report
    cli        lab.cli, lab.__main__                 ``python -m lab``
"""

__version__ = "0.2.0"

# (layer, modules under lab.), bottom first; a module's layer is the one naming its longest prefix
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("utils", "intervals")),
    ("geometry", ("geometry",)),
    ("motion", ("motion",)),
    ("viz", ("viz",)),
    ("data", ("io", "data")),
    ("models", ("models",)),
    ("losses", ("losses",)),
    ("generate", ("generate",)),
    ("train", ("train", "distributed")),
    ("eval", ("eval",)),
    ("runs", ("runs", "pretrained")),
    ("lessons", ("lessons",)),
    ("apps", ("apps",)),
    ("course", ("exercises", "notebooks", "student", "setup_check", "site", "pytest_plugin")),
    ("cli", ("cli", "__main__")),
)
