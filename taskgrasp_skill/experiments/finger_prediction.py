"""Sec. VI-E (Fig. 12): predicting the human finger configuration fcon from the object and the hand pose.

On an 80/20 split of the human handover balanced set (capped to the paper's 1,992 rows: 1,594 training and
398 test cases) three predictors of fcon from {obcl, size, npos, radius, dir}:

- two naive-Bayes networks, fcon the root and the only parent of every other variable, with fcon
  soft-discretised by the SOM (Sec. V-A) or through the GP-LVM latent space (Sec. V-B); prediction is
  eq. 9's weighted sum of the state means under p(fcon state | evidence). Built as
  `TaskNetwork(target="fcon", mandatory=fcon -> child arcs, max_parents=1)`: with every child forced to
  have fcon as parent and at most one parent, the hill climb can only reproduce the naive-Bayes DAG;
- GP regression on the continuous {size, npos, radius, dir} (the paper's inputs; obcl is left out as in
  the paper, size nearly identifies the class anyway).

The error of a case is the Euclidean distance between predicted and true joint angles (radians).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import numpy as np

from taskgrasp_skill.experiments.common import EvalConfig, TaskData, derive_seed

__all__ = ["EVIDENCE", "FconResult", "METHOD_LABELS", "plot_fig12", "render_case", "run_fcon"]

EVIDENCE = ("obcl", "size", "npos", "radius", "dir")
GP_INPUTS = ("size", "npos", "radius", "dir")
METHOD_LABELS = {"som": "BN, SOM", "gplvm": "BN, GP-LVM", "gp": "GP regression", "mean": "training mean"}


@dataclass
class FconResult:
    """Predictions, errors and the pictures' raw material of the fcon experiment."""

    n_train: int
    n_test: int
    test_rows: np.ndarray  # indices into the TaskData
    truth: np.ndarray  # (n_test, dof)
    predictions: dict[str, np.ndarray]  # method -> (n_test, dof)
    errors: dict[str, np.ndarray]  # method -> (n_test,)
    cases: list[int]  # positions in the test set drawn in Fig. 12
    som_posteriors: np.ndarray  # (n_cases, K_som)
    som_unit_states: np.ndarray  # (units,) the cluster of every SOM unit
    som_shape: tuple[int, int]
    latent_grid: np.ndarray  # (2, G) coordinates of the latent picture along its two axes
    latent_density: np.ndarray  # (n_cases, G, G) p(z | evidence)
    latent_points: np.ndarray  # (n_train, 2) training latent points (first two latent dimensions)
    latent_inducing: np.ndarray  # (M, 2)
    latent_predicted: np.ndarray  # (n_cases, 2) eq. 9 latent point
    n_states: dict[str, int] = field(default_factory=dict)
    roundtrip: dict[str, float] = field(default_factory=dict)  # mean error of fcon -> memberships -> eq. 9
    timings: dict[str, float] = field(default_factory=dict)
    wilcoxon_som_gplvm: float = float("nan")  # two-sided p-value of the paired errors
    wilcoxon_som_gp: float = float("nan")


def _naive_bayes(data: TaskData, fcon_disc: object, seed: int) -> object:
    """The naive-Bayes TaskNetwork: fcon -> each of obcl, size, npos, radius, dir."""
    from taskgrasp_skill.bn import TaskNetwork, Variable
    from taskgrasp_skill.database import feature_variables

    spec = {v.name: v for v in feature_variables(data.hand, target=None)}
    variables = [Variable.continuous("fcon", spec["fcon"].dim, fcon_disc)] + [spec[n] for n in EVIDENCE]
    return TaskNetwork(variables, "fcon", mandatory=[("fcon", n) for n in EVIDENCE], max_parents=1,
                       random_state=seed)


def _pick_cases(classes: np.ndarray, n: int, seed: int) -> list[int]:
    """n test positions, one per object class in turn (seeded), so the pictures show different objects."""
    rng = np.random.default_rng(seed)
    by_class = {c: list(rng.permutation(np.flatnonzero(classes == c))) for c in dict.fromkeys(classes.tolist())}
    picked: list[int] = []
    while len(picked) < min(n, len(classes)):
        for c in list(by_class):
            if by_class[c] and len(picked) < n:
                picked.append(int(by_class[c].pop(0)))
    return picked


def run_fcon(data: TaskData, config: EvalConfig) -> FconResult:
    """Fit SOM / GP-LVM naive Bayes and GP regression on 80%, predict fcon on 20% (runs in a worker)."""
    from scipy.stats import wilcoxon
    from sklearn.model_selection import train_test_split

    from taskgrasp_skill.baselines import GPRegression
    from taskgrasp_skill.discretize import LatentDiscretizer, SOMDiscretizer

    seed = derive_seed(config.seed, "fcon")
    n = data.n
    idx = np.arange(n)
    train, test = train_test_split(idx, test_size=int(round(0.2 * n)), stratify=data.features["T"],
                                   random_state=seed)
    train, test = np.sort(train), np.sort(test)
    f = data.features
    ytr, yte = f["fcon"][train], f["fcon"][test]
    timings: dict[str, float] = {}

    t = time.perf_counter()
    SOMDiscretizer(random_state=seed).fit(ytr)
    timings["som_fcon_s"] = time.perf_counter() - t
    latent = LatentDiscretizer(n_inducing=min(config.gplvm_inducing, len(train) // 4), max_iter=config.gplvm_max_iter,
                               random_state=seed)
    t = time.perf_counter()
    latent.fit(ytr)
    timings["gplvm_fcon_s"] = time.perf_counter() - t

    tr_table = {k: f[k][train] for k in ("fcon", *EVIDENCE)}
    te_table = {k: f[k][test] for k in EVIDENCE}
    predictions, posteriors, nets, roundtrip = {}, {}, {}, {}
    for name, disc in (("som", SOMDiscretizer(random_state=seed)), ("gplvm", latent)):
        net = _naive_bayes(data, disc, seed)
        t = time.perf_counter()
        net.fit(tr_table)
        timings[f"nb_{name}_fit_s"] = time.perf_counter() - t
        t = time.perf_counter()
        post = net.posteriors("fcon", te_table)
        predictions[name] = net.discretizers_["fcon"].inverse_transform(post, method="weighted")
        timings[f"nb_{name}_predict_per_case_s"] = (time.perf_counter() - t) / len(test)
        posteriors[name], nets[name] = post, net
        # Discretisation alone: the test fcon through its own memberships and back (no BN inference), which
        # separates what the states can represent from what the evidence can tell about them.
        disc_f = net.discretizers_["fcon"]
        rec = disc_f.inverse_transform(disc_f.transform(yte), method="weighted")
        roundtrip[name] = float(np.mean(np.linalg.norm(rec - yte, axis=1)))

    Xtr = np.column_stack([f[k][train] for k in GP_INPUTS])
    Xte = np.column_stack([f[k][test] for k in GP_INPUTS])
    t = time.perf_counter()
    gp = GPRegression(random_state=seed).fit(Xtr, ytr)
    timings["gp_fit_s"] = time.perf_counter() - t
    predictions["gp"] = gp.predict(Xte)
    predictions["mean"] = np.repeat(ytr.mean(axis=0, keepdims=True), len(test), axis=0)
    errors = {k: np.linalg.norm(v - yte, axis=1) for k, v in predictions.items()}

    cases = _pick_cases(np.asarray(data.object_class)[test], config.fcon_cases, seed)
    som = nets["som"].discretizers_["fcon"]
    lat = nets["gplvm"].discretizers_["fcon"]
    z2 = lat.latent_[:, :2]
    # the picture's window: where the training latent points are (1st-99th percentile, plus a margin)
    lo, hi = np.percentile(z2, 1, axis=0), np.percentile(z2, 99, axis=0)
    pad = 0.15 * (hi - lo)
    g = np.stack([np.linspace(lo[k] - pad[k], hi[k] + pad[k], 90) for k in range(2)])
    gx, gy = np.meshgrid(g[0], g[1])
    Zg = np.zeros((gx.size, lat.inducing_inputs_.shape[1]))
    Zg[:, 0], Zg[:, 1] = gx.ravel(), gy.ravel()
    comp = np.exp(lat.latent_log_density(Zg))  # (G*G, M): N(z; x_uk, s_k I)
    dens = np.stack([(comp @ posteriors["gplvm"][c]).reshape(gx.shape) for c in cases]) if cases else np.zeros((0,))
    w_som = wilcoxon(errors["som"], errors["gplvm"]).pvalue if len(test) > 5 else float("nan")
    w_gp = wilcoxon(errors["som"], errors["gp"]).pvalue if len(test) > 5 else float("nan")
    return FconResult(
        len(train), len(test), test, yte, predictions, errors, cases,
        posteriors["som"][cases], np.asarray(som.unit_labels_), tuple(int(s) for s in som.som_shape_), g, dens,
        z2, lat.inducing_inputs_[:, :2], (posteriors["gplvm"][cases] @ lat.inducing_inputs_)[:, :2],
        {"som": int(som.n_states_), "gplvm": int(lat.n_states_)}, roundtrip, timings, float(w_som), float(w_gp))


def render_case(data: TaskData, row: int, q: np.ndarray, width: int = 300, height: int = 260) -> np.ndarray:
    """The human hand at joint angles q (clipped to its limits) at the row's palm pose, holding its object."""
    import mujoco

    from taskgrasp_skill.envs.grasp_world import GraspWorld
    from taskgrasp_skill.envs.objects import get_generator
    from taskgrasp_skill.envs.render import render
    from taskgrasp_skill.hands import get_hand

    spec = get_hand(data.hand)
    params = {k: v for k, v in json.loads(data.object_params[row]).items() if k != "bbox"}
    obj = get_generator(str(data.object_class[row])).build(seed=int(data.object_seed[row]), **params)
    world = GraspWorld(spec, obj)
    pose = np.asarray(data.object_T_palm[row], dtype=float).reshape(4, 4)
    world.set_palm_pose(pose)
    world.set_fingers(np.clip(np.asarray(q, dtype=float), spec.lower, spec.upper))
    mujoco.mj_forward(world.model, world.data)
    # Look at the point between the palm and the object's centre, half from the back of the hand and half from
    # the side away from the thumb: both the finger curl and the object stay in view.
    palm = pose[:3, 3]
    view = pose[:3, 1] + pose[:3, 2]
    view /= np.linalg.norm(view)
    azimuth = float(np.degrees(np.arctan2(view[1], view[0])))
    elevation = float(np.clip(np.degrees(np.arcsin(np.clip(view[2], -1.0, 1.0))), -60.0, 60.0))
    return render(world.model, world.data, tuple(0.5 * palm), 0.32, azimuth=azimuth, elevation=elevation,
                  width=width, height=height)


def plot_fig12(result: FconResult, images: dict[tuple[int, str], np.ndarray], case_labels: list[str],
               path: str) -> None:
    """Fig. 12: per case the SOM and latent posteriors, the hand at true / predicted fcon; errors below."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.gridspec import GridSpec

    n_cases = len(result.cases)
    fig = plt.figure(figsize=(4.8 * max(n_cases, 1), 13.0))
    gs = GridSpec(5, 2 * max(n_cases, 1), figure=fig, height_ratios=[0.8, 0.8, 1.0, 1.0, 0.8], hspace=0.32,
                  wspace=0.06, top=0.92, bottom=0.04)
    order = ("true", "som", "gplvm", "gp")
    titles = {"true": "true fcon", "som": "BN, SOM", "gplvm": "BN, GP-LVM", "gp": "GP regression"}
    for c, pos in enumerate(result.cases):
        ax = fig.add_subplot(gs[0, 2 * c:2 * c + 2])
        p_unit = result.som_posteriors[c][result.som_unit_states].reshape(result.som_shape)
        ax.imshow(p_unit, cmap="viridis", vmin=0, vmax=max(float(p_unit.max()), 1e-9), aspect="auto")
        ax.set_title(f"case {c + 1}: {case_labels[c]}\np(SOM state | object, hand pose) per map unit, "
                     f"max {p_unit.max():.2f}", fontsize=8.5)
        ax.set_xticks([])
        ax.set_yticks([])
        ax = fig.add_subplot(gs[1, 2 * c:2 * c + 2])
        g = result.latent_grid
        ax.contourf(g[0], g[1], result.latent_density[c], levels=20, cmap="viridis")
        ax.set_xlim(g[0][0], g[0][-1])
        ax.set_ylim(g[1][0], g[1][-1])
        ax.scatter(result.latent_points[:, 0], result.latent_points[:, 1], s=2, c="w", alpha=0.25, lw=0)
        ax.scatter(result.latent_inducing[:, 0], result.latent_inducing[:, 1], s=14, c="orange", marker="x", lw=1)
        ax.scatter(*result.latent_predicted[c], s=60, c="red", marker="*")
        ax.set_title("p(z | object, hand pose) in the GP-LVM latent space\n(x: states, *: eq. 9 point)",
                     fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        for k, method in enumerate(order):
            ax = fig.add_subplot(gs[2 + k // 2, 2 * c + k % 2])
            ax.imshow(images[(c, method)])
            err = "" if method == "true" else f"\nerror {result.errors[method][pos]:.2f} rad"
            ax.set_title(titles[method] + err, fontsize=9)
            ax.set_axis_off()
    ax = fig.add_subplot(gs[4, :])
    methods = ["som", "gplvm", "gp", "mean"]
    means = [float(np.mean(result.errors[m])) for m in methods]
    stds = [float(np.std(result.errors[m])) for m in methods]
    ax.bar(range(4), means, yerr=stds, capsize=6, color=["#4daf4a", "#984ea3", "#377eb8", "0.7"])
    for k, (m, s) in enumerate(zip(means, stds)):
        ax.text(k, m + s + 0.02, f"{m:.2f} ± {s:.2f}", ha="center", va="bottom", fontsize=9)
    ax.set_xticks(range(4), [METHOD_LABELS[m] for m in methods])
    ax.set_ylabel("‖fcon_pred − fcon_true‖ (rad)")
    ax.set_title(f"reconstruction error over {result.n_test} test cases (mean ± std); "
                 f"trained on {result.n_train}", fontsize=10)
    ax.set_ylim(0, max(m + s for m, s in zip(means, stds)) * 1.25)
    fig.suptitle("Fig. 12 (ours): predicting the human finger configuration from object and hand pose", x=0.01,
                 y=0.985, ha="left", fontsize=12)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
