"""Loss curves of trainings (matplotlib Figure without pyplot; the project's figure style)."""
from __future__ import annotations

from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from ...analysis.figures import PANEL_SIZE, _style_context, save_figure

# Components drawn beside the total, per objective (dashed), and the running mean (dotted).
_COMPONENTS = ("listwise", "task1", "triplet")


def plot_loss_curves(histories: dict, out_pdf=None, out_png=None, title: str | None = None
                     ) -> Figure:
    """One panel per training (label -> history, or label -> TrainedModel): the objective over
    all training queries after each epoch (epoch 0 = the start), its components, the
    objective over the held-out scene's queries beside it (where the history has it) with the
    epoch the model kept, and the running mean of the batch losses during the epoch. Writes PDF / PNG if paths are
    given (through ``atomic_path``, no timestamps: same history, same bytes)."""
    items = [(str(label), getattr(h, "history", h),
              (getattr(h, "meta", None) or {}).get("selected_epoch")
              if not (getattr(h, "meta", None) or {}).get("fine_tuned") else None)
             for label, h in histories.items()]
    if not items:
        raise ValueError("plot_loss_curves: no training history to plot")
    with _style_context():
        fig = Figure(figsize=(max(PANEL_SIZE[0] * len(items) + 0.4, 6.0), PANEL_SIZE[1] + 0.9),
                     layout="constrained")
        axes = fig.subplots(1, len(items), squeeze=False)[0]
        for ax, (label, history, selected) in zip(axes, items):
            if not history:
                raise ValueError(f"plot_loss_curves: the history of {label!r} is empty")
            epochs = [h["epoch"] for h in history]
            ax.plot(epochs, [h["loss"] for h in history], marker="o", color="#1f77b4",
                    label="objective, all training queries")
            colours = {"listwise": "#2ca02c", "task1": "#d62728", "triplet": "#ff7f0e"}
            for name in _COMPONENTS:
                # The triplet loss is the whole objective: no separate line.
                if name in history[0] and name != "triplet":
                    ax.plot(epochs, [h[name] for h in history], linestyle="--",
                            color=colours[name], label=name)
            if "heldout_loss" in history[0]:
                ax.plot(epochs, [h["heldout_loss"] for h in history], marker="s",
                        color="#9467bd", label="objective, held-out scene queries")
            if selected is not None and "heldout_loss" in history[0]:
                ax.axvline(selected, color="#9467bd", linestyle="-.", linewidth=0.8,
                           label="epoch kept (lowest held-out objective)")
            running = [(h["epoch"], h["running_loss"]) for h in history if "running_loss" in h]
            if running:
                ax.plot(*zip(*running), linestyle=":", color="#7f7f7f",
                        label="batch mean in the epoch (cropped queries)")
            ax.set_title(label)
            ax.set_xlabel("epoch")
            ax.xaxis.set_major_locator(MaxNLocator(integer=True))
            ax.set_ylim(bottom=0)
        axes[0].set_ylabel("loss")
        handles, labels = {}, []
        for ax in axes:
            for h, l in zip(*ax.get_legend_handles_labels()):
                if l not in handles:
                    handles[l] = h
                    labels.append(l)
        fig.legend([handles[l] for l in labels], labels, loc="outside upper center",
                   ncols=2, frameon=False)
        if title:
            fig.suptitle(title)
    save_figure(fig, out_pdf, out_png)
    return fig
