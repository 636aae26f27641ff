"""Fig. 8: the learned task network of every (hand, task), drawn as a layered DAG (matplotlib only).

The drawn network is learned like the paper's: HITON-MB + SVM on the whole (capped) balanced set of the
(hand, task), then structure and CPTs on the discretised selected features. Nodes are coloured by Fig. 9
group (T task, O object, A action, C constraint); layers follow the longest path from a root.
"""

from __future__ import annotations

import textwrap
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from taskgrasp_skill.experiments.common import EvalConfig, TaskData, derive_seed
from taskgrasp_skill.features import features_for

__all__ = ["GROUP_COLOURS", "FinalNetwork", "draw_network", "fit_final_networks", "layered_layout", "plot_fig8",
           "structure_seconds"]

GROUP_COLOURS = {"T": "#f4a6a6", "O": "#fdd49e", "A": "#a6c8f4", "C": "#b8e3a8"}
_GROUP = {f.name: f.group for f in features_for(1)} | {"T": "T"}


@dataclass
class FinalNetwork:
    """The (hand, task) networks learned on all rows: selected (Fig. 8) and all-feature (Fig. 11)."""

    hand: str
    task: str
    n_rows: int
    selected: list[str]
    arcs: list[tuple[str, str]]
    full_arcs: list[tuple[str, str]]
    timings: dict[str, float] = field(default_factory=dict)


def structure_seconds(net: object, features: dict[str, np.ndarray]) -> float:
    """Seconds to learn structure + CPTs alone (no discretisation) on the network's own training codes."""
    from taskgrasp_skill.bn import learn_bn

    names = list(net.variables_)
    codes = np.zeros((len(features["T"]), len(names)), dtype=np.int64)
    for j, name in enumerate(names):
        var = net.variables_[name]
        col = features[name]
        if var.kind == "discrete":
            lookup = {s: i for i, s in enumerate(var.states)}
            codes[:, j] = [lookup[v] for v in np.asarray(col).tolist()]
        else:
            codes[:, j] = np.argmax(net.discretizers_[name].transform(np.asarray(col, dtype=float)), axis=1)
    cards = [net.cardinalities_[n] for n in names]
    t = time.perf_counter()
    learn_bn(codes, names, cards, root=net.target, prior=net.prior, ess=net.ess)
    return time.perf_counter() - t


def _query_seconds(net: object, features: dict[str, np.ndarray], names: Sequence[str], n: int) -> float:
    """Median seconds of one single-observation query p(T | x) over the first n rows."""
    times = []
    for i in range(min(n, len(features["T"]))):
        ev = {k: features[k][i] for k in names}
        t = time.perf_counter()
        net.posterior("T", ev)
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def fit_final_networks(data: TaskData, config: EvalConfig) -> tuple[FinalNetwork, object]:
    """Select and learn the Fig. 8 network and the all-feature network on every row; time the steps."""
    from taskgrasp_skill.train import select_task_features, train_task_network

    seed = derive_seed(config.seed, "final", data.hand, data.task)
    f = data.features
    timings = {}
    t = time.perf_counter()
    selected = select_task_features(f, data.hand, seed=seed)
    timings["select_s"] = time.perf_counter() - t
    t = time.perf_counter()
    net = train_task_network(f, data.hand, selected, seed=seed)
    timings["bn_fit_s"] = time.perf_counter() - t
    t = time.perf_counter()
    full = train_task_network(f, data.hand, None, seed=seed)
    timings["bn_full_fit_s"] = time.perf_counter() - t
    timings["structure_selected_s"] = structure_seconds(net, f)
    timings["structure_full_s"] = structure_seconds(full, f)
    timings["query_selected_s"] = _query_seconds(net, f, selected, config.timing_queries)
    timings["query_full_s"] = _query_seconds(full, f, [n for n in full.variables_ if n != "T"], config.timing_queries)
    timings["n_variables_full"] = float(len(full.variables_))
    result = FinalNetwork(data.hand, data.task, data.n, list(selected), [tuple(a) for a in net.arcs],
                          [tuple(a) for a in full.arcs], timings)
    return result, full


def layered_layout(nodes: Sequence[str], arcs: Sequence[tuple[str, str]]) -> dict[str, tuple[float, float]]:
    """(x, y) per node: y = -layer (longest path from a root), x spread in a layer by parents' barycentre."""
    nodes = list(nodes)
    parents = {n: [a for a, b in arcs if b == n] for n in nodes}
    layer: dict[str, int] = {}

    def depth(n: str, seen: frozenset = frozenset()) -> int:
        if n not in layer:
            if n in seen:  # not a DAG; cannot happen for a BN, but never recurse forever
                return 0
            layer[n] = 1 + max((depth(p, seen | {n}) for p in parents[n]), default=-1)
        return layer[n]

    for n in nodes:
        depth(n)
    n_layers = max(layer.values()) + 1
    pos: dict[str, tuple[float, float]] = {}
    for k in range(n_layers):
        members = [n for n in nodes if layer[n] == k]
        if k:
            # order by the mean x of already placed parents: fewer crossings than the input order
            members.sort(key=lambda n: np.mean([pos[p][0] for p in parents[n]]) if parents[n] else 0.5)
        for i, n in enumerate(members):
            # a wide layer uses the whole width and zig-zags vertically, so its labels do not overlap
            x = (i + 0.5) / len(members) if len(members) > 3 else (i + 1) / (len(members) + 1)
            dy = 0.28 * (1 if i % 2 else -1) if len(members) > 4 else 0.0
            pos[n] = (x, -float(k) + dy)
    return pos


def draw_network(ax: object, nodes: Sequence[str], arcs: Sequence[tuple[str, str]], title: str = "") -> None:
    """Draw a DAG on a matplotlib axis: coloured boxes per node, arrows clipped to the boxes."""
    pos = layered_layout(nodes, arcs)
    bottom = min(y for _, y in pos.values())
    texts = {}
    for n, (x, y) in pos.items():
        texts[n] = ax.text(x, y, n, ha="center", va="center", fontsize=8.5, zorder=3,
                           fontweight="bold" if n == "T" else "normal",
                           bbox=dict(boxstyle="round,pad=0.35", fc=GROUP_COLOURS[_GROUP.get(n, "A")], ec="0.3",
                                     lw=0.8))
    for a, b in arcs:
        skip = abs(pos[a][1] - pos[b][1]) > 1.6 or abs(pos[a][1] - pos[b][1]) < 0.6
        ax.annotate("", xy=pos[b], xytext=pos[a], zorder=2,
                    arrowprops=dict(arrowstyle="-|>", color="0.25", lw=0.9, mutation_scale=10, shrinkA=1,
                                    shrinkB=1, patchA=texts[a].get_bbox_patch(), patchB=texts[b].get_bbox_patch(),
                                    connectionstyle=f"arc3,rad={0.25 if skip else 0.0}"))
    ax.set_xlim(-0.05, 1.05)
    ax.set_ylim(bottom - 0.6, 0.6)
    ax.set_axis_off()
    if title:
        ax.set_title(title, fontsize=10)


def plot_fig8(finals: Sequence[FinalNetwork], hands: Sequence[str], tasks: Sequence[str],
              selection_rate: dict[tuple[str, str, str], float], trials: int, path: str) -> None:
    """Fig. 8: one panel per (hand, task) with the network and its selected features (and how often chosen)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    by_key = {(f.hand, f.task): f for f in finals}
    fig, axes = plt.subplots(len(hands), len(tasks), figsize=(3.3 * len(tasks), 3.7 * len(hands)), squeeze=False)
    for i, hand in enumerate(hands):
        for j, task in enumerate(tasks):
            ax = axes[i, j]
            f = by_key.get((hand, task))
            if f is None:
                ax.set_axis_off()
                ax.text(0.5, 0.5, f"{hand} / {task}\nskipped (too few positives)", ha="center", va="center",
                        fontsize=9, c="0.4", transform=ax.transAxes)
                continue
            draw_network(ax, ["T", *f.selected], f.arcs, f"{hand} / {task.replace('_', ' ')} (N={f.n_rows})")
            rates = [f"{n} {selection_rate.get((hand, task, n), 0.0):.0%}" for n in f.selected]
            ax.text(0.5, -0.02, "selected (share of trials):\n" + textwrap.fill(", ".join(rates), 44),
                    transform=ax.transAxes, ha="center", va="top", fontsize=7.5)
    legend = [Patch(fc=c, ec="0.3", label=l) for l, c in
              (("task T", GROUP_COLOURS["T"]), ("object O", GROUP_COLOURS["O"]), ("action A", GROUP_COLOURS["A"]),
               ("constraint C", GROUP_COLOURS["C"]))]
    fig.legend(handles=legend, loc="upper right", ncol=4, fontsize=9, frameon=False)
    fig.suptitle(f"Fig. 8 (ours): task networks learned on all rows after HITON selection; percentages: share "
                 f"of the {trials} hold-out trials that selected the feature", x=0.01, ha="left", fontsize=11)
    fig.tight_layout(rect=(0, 0.01, 1, 0.96), h_pad=3.0)
    fig.savefig(path, dpi=100)
    plt.close(fig)
