"""lab.lessons.diagrams: the VRNN block diagram is drawn from the config it is given."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from lab.lessons.diagrams import draw_vrnn  # noqa: E402
from lab.models import VRNNConfig  # noqa: E402


def _texts(ax):
    return " | ".join(t.get_text() for t in ax.texts) + " | " + ax.get_title()


def test_diagram_labels_follow_the_config():
    fig, ax = draw_vrnn(VRNNConfig())
    s = _texts(ax)
    assert "GRU$^t_{enc}$ (64)" in s and "GRU$^p_{enc}$ (256)" in s and "alpha = 0.9" in s
    assert "(132)" in s and "LSTM" not in s
    plt.close(fig)
    fig, ax = draw_vrnn(VRNNConfig(rnn="lstm", alpha=0.0, pose_hidden=100))
    s = _texts(ax)
    assert "LSTM$^p_{dec}$" in s and "(100)" in s and "alpha = 0" in s and "GRU" not in s
    # two streams x (11 stages, 2 of them circles) -> 22 patches for boxes/circles, plus arrows
    assert sum(type(p).__name__ in ("FancyBboxPatch", "Circle") for p in ax.patches) == 22
    plt.close(fig)
