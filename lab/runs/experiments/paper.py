"""The paper's side of every comparison: its numbers, transcribed from Tables 2-4, the scale it
ran at (``PAPER_SCALE``, not run here), and its three generation prefixes (Sec. 4.4)."""

PREFIXES = ("1-frame", "10%", "50%")

PAPER_SCALE = {
    "data": "AMASS ACCAD (252 seqs) or CMU (2061 seqs) at 120 Hz; test HumanEva (28) and MPI-Mosh (77)",
    "C": "VRNNConfig.paper_scale(): hidden 1000 per stream, latent 32 (the paper gives widths only for QuaterNet)",
    "Q/VQ": "QuaterNetConfig.paper_scale(): 2-layer GRU, hidden 1000, noise 32 (A.1)",
    "S": "STCNConfig(levels=7) receptive field 128 (A.1); widths not given in the paper",
    "loss": "λ_ts = 5, λ_vp = 1e-4 (VPoser), λ_KL = 1, no annealing (Sec. 3.3)",
}


def _pt(a, b):  # (PSER, PSKLD x 1e-3)
    return {"pser": a, "pskld_1e3": b}


# The paper's numbers, transcribed from Tables 2-4 (H = HumanEva, M = MPI-Mosh test sets).
PAPER: dict = {
    "table2": {  # e_rec, e_trec, -log P (None: not given; S's -log P is not comparable, "*")
        "H": {
            "Q-ACCAD": (0.013, 0.002, None), "VQ-ACCAD": (0.301, 0.005, 0.325), "VQ-aRes-ACCAD": (0.023, 0.002, 0.047),
            "VQ-CMU": (0.302, 0.005, 0.326), "VQ-aRes-CMU": (0.031, 0.002, 0.041), "S-ACCAD": (0.091, 0.005, 0.130),
            "S-CMU": (0.063, 0.003, 0.108), "C-LSTM-ACCAD": (0.256, 0.005, 0.283),
            "C-aRes-LSTM-ACCAD": (0.040, 0.002, 0.053), "C-aRes-GRU-ACCAD": (0.031, 0.002, 0.043),
            "C-LSTM-CMU": (0.071, 0.003, 0.091),
            "C-aRes-LSTM-CMU": (0.010, 0.002, 0.022), "C-aRes-GRU-CMU": (0.009, 0.002, 0.021),
        },
        "M": {
            "Q-ACCAD": (0.013, 0.001, None), "VQ-ACCAD": (0.171, 0.004, 0.190), "VQ-aRes-ACCAD": (0.015, 0.001, 0.034),
            "VQ-CMU": (0.173, 0.004, 0.192), "VQ-aRes-CMU": (0.019, 0.001, 0.024), "S-ACCAD": (0.088, 0.005, 0.126),
            "S-CMU": (0.056, 0.003, 0.099), "C-LSTM-ACCAD": (0.155, 0.004, 0.178),
            "C-aRes-LSTM-ACCAD": (0.017, 0.001, 0.024), "C-aRes-GRU-ACCAD": (0.016, 0.001, 0.023),
            "C-LSTM-CMU": (0.060, 0.003, 0.078),
            "C-aRes-LSTM-CMU": (0.008, 0.001, 0.015), "C-aRes-GRU-CMU": (0.007, 0.001, 0.015),
        },
    },
    "table3": {  # per prefix (1-frame, 10%, 50%): PSER / PSKLD (x 1e-3)
        "H": {
            "VQ-aRes-ACCAD": [_pt(-0.57, 0.91), _pt(-0.53, 1.00), _pt(-0.51, 1.70)],
            "VQ-aRes-CMU": [_pt(-0.74, 0.95), _pt(-0.72, 1.01), _pt(-0.63, 1.62)],
            "S-ACCAD": [_pt(-0.72, 0.91), _pt(-0.72, 0.96), _pt(-0.67, 1.50)],
            "C-aRes-LSTM-ACCAD": [_pt(-0.44, 0.82), _pt(-0.36, 0.89), _pt(-0.41, 1.53)],
            "C-aRes-GRU-ACCAD": [_pt(-0.31, 0.82), _pt(-0.30, 0.86), _pt(-0.29, 1.45)],
            "C-aRes-LSTM-CMU": [_pt(0.05, 0.92), _pt(0.01, 1.00), _pt(-0.07, 1.64)],
            "C-aRes-GRU-CMU": [_pt(-0.16, 0.88), _pt(-0.16, 0.91), _pt(-0.22, 1.48)],
        },
        "M": {
            "VQ-aRes-ACCAD": [_pt(-0.61, 1.37), _pt(-0.59, 1.50), _pt(-0.54, 2.31)],
            "VQ-aRes-CMU": [_pt(-0.78, 1.60), _pt(-0.70, 1.63), _pt(-0.59, 2.53)],
            "S-ACCAD": [_pt(-0.87, 1.98), _pt(-0.76, 1.82), _pt(-0.69, 2.83)],
            "C-aRes-LSTM-ACCAD": [_pt(-0.68, 1.44), _pt(-0.54, 1.48), _pt(-0.42, 2.34)],
            "C-aRes-GRU-ACCAD": [_pt(-0.34, 1.24), _pt(-0.33, 1.38), _pt(-0.36, 2.28)],
            "C-aRes-LSTM-CMU": [_pt(-0.11, 1.25), _pt(-0.13, 1.36), _pt(-0.14, 2.17)],
            "C-aRes-GRU-CMU": [_pt(-0.28, 1.23), _pt(-0.29, 1.33), _pt(-0.28, 2.10)],
        },
    },
    "table4": {  # diversity (std of 3 samples) per prefix
        "H": {
            "VQ-aRes-ACCAD": [0.10, 0.12, 0.10], "VQ-aRes-CMU": [0.007, 0.008, 0.01], "S-ACCAD": [0.03, 0.04, 0.05],
            "C-aRes-LSTM-ACCAD": [0.09, 0.10, 0.08], "C-aRes-GRU-ACCAD": [0.12, 0.11, 0.10],
            "C-aRes-LSTM-CMU": [0.22, 0.20, 0.16], "C-aRes-GRU-CMU": [0.15, 0.15, 0.13],
        },
        "M": {
            "VQ-aRes-ACCAD": [0.09, 0.09, 0.07], "VQ-aRes-CMU": [0.008, 0.01, 0.02], "S-ACCAD": [0.02, 0.04, 0.05],
            "C-aRes-LSTM-ACCAD": [0.06, 0.10, 0.10], "C-aRes-GRU-ACCAD": [0.12, 0.12, 0.11],
            "C-aRes-LSTM-CMU": [0.21, 0.20, 0.17], "C-aRes-GRU-CMU": [0.17, 0.17, 0.15],
        },
    },
}

