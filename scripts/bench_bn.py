"""Benchmark the Bayesian-network stack against pgmpy on a paper-like 8-variable network.

Data: N rows (default 2,000) sampled from a fixed network shaped like the paper's task networks
(binary T; obcl, size, npos, dir, radius, fcon, fvol with 2-15 states). Timed, ours vs pgmpy in
the same run on the same data and evidence:
  * structure learning (Chow-Liu start + hill climbing on BIC) plus BDeu parameters
    (ours: taskgrasp_skill.bn.learn_bn on pyAgrum; pgmpy: HillClimbSearch 'bic-d' + BayesianEstimator);
  * one goal-inference query p(T | all other variables), hard and soft (likelihood) evidence
    (ours: pyAgrum LazyPropagation through Inference; pgmpy: VariableElimination);
  * the batch path per row (BatchPosterior over all N rows at once);
  * p(evidence, T = 1) as the skill scores grasp hypotheses (obcl, size hard; npos, dir soft; the rest
    unobserved): batched over N rows (evidence_probabilities) against pyAgrum one row at a time.
BLAS threads are capped to 1 (threadpoolctl) and pyAgrum runs single-threaded; times are medians
(single queries: the median over queries), which resists preemption on shared cores.

    python scripts/bench_bn.py [--n 2000] [--repeats 5] [--seed 0]
"""

from __future__ import annotations

import argparse
import logging
import time
import warnings

import numpy as np
import pyagrum as gum
from threadpoolctl import threadpool_limits

from taskgrasp_skill.bn import BatchPosterior, Inference, chow_liu_arcs, learn_bn
from taskgrasp_skill.bn.infer import evidence_probabilities

warnings.simplefilter("ignore", FutureWarning)
logging.getLogger("pgmpy").setLevel(logging.ERROR)

# Cardinalities in the range of the paper's discretisations (Fig. 8): T binary, SOM states up to 15.
CARDS = {"T": 2, "obcl": 4, "size": 8, "npos": 15, "dir": 12, "radius": 5, "fcon": 10, "fvol": 6}
ARCS = [("T", "obcl"), ("T", "npos"), ("T", "fvol"), ("obcl", "size"), ("obcl", "npos"),
        ("npos", "dir"), ("dir", "fcon"), ("fcon", "radius"), ("size", "fvol")]  # fmt: skip


def paper_like_bn(seed: int) -> gum.BayesNet:
    """The benchmark's ground-truth network with Dirichlet(0.3) CPT rows (clear dependencies)."""
    rng = np.random.default_rng(seed)
    bn = gum.BayesNet("bench")
    for name, k in CARDS.items():
        bn.add(gum.RangeVariable(name, name, 0, k - 1))
    for a, b in ARCS:
        bn.addArc(a, b)
    for name in CARDS:
        shape = bn.cpt(name).toarray().shape
        rows = rng.dirichlet(np.full(shape[-1], 0.3), size=int(np.prod(shape[:-1])))
        bn.cpt(name).fillWith(rows.ravel().tolist())
    bn.cpt("T").fillWith([0.5, 0.5])  # balanced positives and negatives, as the paper's data sets
    return bn


def timeit(fn, repeats: int) -> float:
    """Median wall time of `fn()` in seconds."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from pgmpy.estimators import BayesianEstimator, HillClimbSearch
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.inference import VariableElimination
    from pgmpy.models import DiscreteBayesianNetwork

    truth = paper_like_bn(args.seed)
    gum.initRandom(args.seed)
    gen = gum.BNDatabaseGenerator(truth)
    gen.drawSamples(args.n)
    names = list(CARDS)
    df = gen.to_pandas()[names].astype(int)
    codes = df.to_numpy()
    cards = [CARDS[n] for n in names]
    rng = np.random.default_rng(args.seed)

    with threadpool_limits(limits=1):
        # ---------------------------------------------------------------- structure + parameters
        t_ours = timeit(lambda: learn_bn(df, cardinalities=cards, root="T"), args.repeats)
        bn = learn_bn(df, cardinalities=cards, root="T")
        state_names = {n: list(range(CARDS[n])) for n in names}
        df_str = df.astype(str)  # pgmpy reads integer columns as continuous
        str_states = {n: [str(k) for k in range(CARDS[n])] for n in names}

        def pgmpy_learn() -> DiscreteBayesianNetwork:
            start = DiscreteBayesianNetwork()
            start.add_nodes_from(names)
            start.add_edges_from((names[u], names[v]) for u, v in chow_liu_arcs(codes, cards, 0))
            dag = HillClimbSearch(df_str, state_names=str_states).estimate(
                scoring_method="bic-d", start_dag=start, show_progress=False
            )
            model = DiscreteBayesianNetwork(dag.edges())
            model.add_nodes_from(names)
            est = BayesianEstimator(model, df_str, state_names=str_states)
            model.add_cpds(*est.get_parameters(prior_type="BDeu", equivalent_sample_size=1))
            return model

        t_pgmpy = timeit(pgmpy_learn, max(1, args.repeats // 2))

        # pgmpy answers queries on *our* network, so both engines solve identical problems.
        model = DiscreteBayesianNetwork()
        model.add_nodes_from(names)
        model.add_edges_from((bn.variable(a).name(), bn.variable(b).name()) for a, b in bn.arcs())
        for n in names:
            cpt = bn.cpt(n)
            axes = list(reversed(cpt.names))
            arr = cpt.toarray()
            model.add_cpds(TabularCPD(n, CARDS[n], arr.reshape(-1, CARDS[n]).T, evidence=axes[:-1] or None,
                                      evidence_card=[CARDS[p] for p in axes[:-1]] or None))  # fmt: skip
        ve = VariableElimination(model)

        # ------------------------------------------------------------------------ single queries
        observed = names[1:]
        rows = codes[rng.integers(len(codes), size=args.queries), 1:]
        soft_vars = ("npos", "dir")
        liks = {v: rng.uniform(0.01, 1.0, size=(args.queries, CARDS[v])) for v in soft_vars}
        engine = Inference(bn)

        def ev(i: int, soft: bool) -> dict:
            e = {n: int(s) for n, s in zip(observed, rows[i])}
            if soft:
                for v in soft_vars:
                    e[v] = liks[v][i]
            return e

        results = {}
        for soft in (False, True):
            evs = [ev(i, soft) for i in range(args.queries)]
            ours, t_ours_q = [], []
            for e in evs:  # per-query median: robust to preemption on shared cores
                t0 = time.perf_counter()
                ours.append(engine.posterior("T", e))
                t_ours_q.append(time.perf_counter() - t0)
            t_q = float(np.median(t_ours_q))
            m = min(args.queries, 40)  # pgmpy is slow: fewer queries
            theirs, t_theirs_q = [], []
            for e in evs[:m]:
                hard = {k: v for k, v in e.items() if np.ndim(v) == 0}
                virtual = [TabularCPD(k, CARDS[k], np.reshape(v, (-1, 1)), state_names={k: state_names[k]})
                           for k, v in e.items() if np.ndim(v) == 1]  # fmt: skip
                t0 = time.perf_counter()
                theirs.append(ve.query(["T"], evidence=hard, virtual_evidence=virtual or None,
                                       show_progress=False).values)  # fmt: skip
                t_theirs_q.append(time.perf_counter() - t0)
            t_qp = float(np.median(t_theirs_q))
            err = float(np.max(np.abs(np.array(ours[:m]) - np.array(theirs))))

            # ----------------------------------------------------------------- batch path
            batch_ev = {n: codes[:, j + 1] for j, n in enumerate(observed)}
            if soft:
                for v in soft_vars:
                    batch_ev[v] = rng.uniform(0.01, 1.0, size=(args.n, CARDS[v]))
            bp = BatchPosterior(bn, "T", observed)
            t_b = timeit(lambda: bp(batch_ev), args.repeats) / args.n
            out = bp(batch_ev)
            def row(i: int) -> dict:
                return {n: batch_ev[n][i] if np.ndim(batch_ev[n][i]) else int(batch_ev[n][i]) for n in observed}

            check = np.stack([engine.posterior("T", row(i)) for i in range(50)])
            err_b = float(np.max(np.abs(out[:50] - check)))
            results[soft] = (t_q, t_qp, err, t_b, err_b)

        # ------------------------------------------------- p(evidence, T = 1), as grasps are ranked
        j_size = names.index("size")
        score_ev = {"obcl": np.eye(CARDS["obcl"])[codes[:, 1]], "size": np.eye(CARDS["size"])[codes[:, j_size]],
                    "T": np.eye(2)[np.ones(args.n, dtype=int)]}  # fmt: skip
        for v in soft_vars:
            lik = rng.uniform(0.01, 1.0, size=(args.n, CARDS[v]))
            score_ev[v] = lik / lik.max(axis=1, keepdims=True)  # as the networks pass them: maximum one
        t_jb = timeit(lambda: evidence_probabilities(bn, score_ev), args.repeats) / args.n
        joint_b = evidence_probabilities(bn, score_ev)
        m = min(args.n, 200)
        t_jr, joint_r = [], []
        for i in range(m):
            e = {"obcl": int(codes[i, 1]), "size": int(codes[i, j_size]), "T": 1,
                 **{v: score_ev[v][i].tolist() for v in soft_vars}}  # fmt: skip
            t0 = time.perf_counter()
            joint_r.append(engine.evidence_probability(e))
            t_jr.append(time.perf_counter() - t0)
        t_jr = float(np.median(t_jr))
        err_j = float(np.max(np.abs(joint_b[:m] - np.array(joint_r)) / np.array(joint_r)))

    print(f"BN benchmark: N={args.n}, {len(names)} variables (states {min(cards)}-{max(cards)}), "
          f"1 BLAS thread, pyAgrum {gum.__version__}")  # fmt: skip
    print(f"learned arcs: {bn.sizeArcs()} (truth {len(ARCS)})")
    print(f"{'task':44s} {'ours':>12s} {'pgmpy':>12s} {'speed-up':>9s}  target")
    print(f"{'structure (MWST + HC/BIC) + BDeu CPTs':44s} {t_ours * 1e3:10.2f}ms {t_pgmpy * 1e3:10.1f}ms "
          f"{t_pgmpy / t_ours:8.1f}x  < 50 ms")  # fmt: skip
    for soft, label in ((False, "hard"), (True, "soft npos,dir")):
        t_q, t_qp, err, t_b, err_b = results[soft]
        print(f"{'query p(T | 7 observed, ' + label + ')':44s} {t_q * 1e6:10.1f}us {t_qp * 1e6:10.1f}us "
              f"{t_qp / t_q:8.1f}x  < 100 us   (max |diff| {err:.1e})")  # fmt: skip
        print(f"{'batch path per row (' + label + ')':44s} {t_b * 1e6:10.3f}us {t_qp * 1e6:10.1f}us "
              f"{t_qp / t_b:8.0f}x  < 5 us     (pyAgrum/batch {t_q / t_b:.0f}x; max |diff| {err_b:.1e})")  # fmt: skip
    print(f"{'p(e, T = 1) per row, batch vs pyAgrum rows':44s} {t_jb * 1e6:10.3f}us {t_jr * 1e6:10.1f}us "
          f"{t_jr / t_jb:8.0f}x  (pyAgrum's column; max relative |diff| {err_j:.1e})")  # fmt: skip


if __name__ == "__main__":
    main()
