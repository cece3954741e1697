"""Figures (matplotlib, headless)."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402


def replay_pwm_figure(result, title: str = ""):
    """Reconstructed vs logged PWM per motor [us] over time [s]; returns the Figure."""
    table = result.table
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    for i, ax in enumerate(axes, start=1):
        if f"pwm_logged_{i}" in table:
            ax.plot(table["t"], table[f"pwm_logged_{i}"], lw=1.2, color="0.55", label="logged")
        ax.plot(table["t"], table[f"pwm_{i}"], lw=0.8, color="C0", label="replayed")
        ax.set_ylabel(f"motor {i} PWM [us]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", frameon=False, ncols=2)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{title}: {result.note}", fontsize=9)
    return fig
