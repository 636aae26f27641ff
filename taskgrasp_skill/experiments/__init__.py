"""The paper's experiments (Sec. VI) on a grasp database, from one command (`taskgrasp evaluate`).

    from taskgrasp_skill.experiments import EvalConfig, run_evaluation
    report = run_evaluation("taskgrasp_db", "report", EvalConfig.make(quick=True))

Modules: `table1` (Table I), `networks` (Fig. 8), `goal_inference` (Algorithm VI.2, Fig. 10),
`likelihood_maps` (Fig. 11), `finger_prediction` (Fig. 12), `runtime`, `findings` (the paper's
statements checked against the run), `report` (Markdown), `runner` (the whole run).
"""

from taskgrasp_skill.experiments.common import EvalConfig
from taskgrasp_skill.experiments.runner import EvaluationReport, run_evaluation

__all__ = ["EvalConfig", "EvaluationReport", "run_evaluation"]
