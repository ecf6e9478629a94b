"""Evaluation during training: the main task under both protocols, per split, into eval.json and
the metrics rows."""
from __future__ import annotations

from typing import Callable, Dict, Tuple

from auxdistill.config.schema import ScaleConfig, TaskConfig
from auxdistill.envs.factory import TaskLayout
from auxdistill.evaluate import evaluate_protocols, task_quotas
from auxdistill.rundir import DETERMINISTIC, STOCHASTIC, RunDir, write_eval_json

# (layout, seed, split, difficulty) -> env
EvalEnvBuilder = Callable[..., object]


class TrainingEvaluator:
    def __init__(self, task: TaskConfig, scale: ScaleConfig, seed: int, eval_onehot: int,
                 builder: EvalEnvBuilder, run_dir: RunDir):
        self.task, self.scale, self.seed = task, scale, seed
        self.builder, self.run_dir = builder, run_dir
        self.layout = TaskLayout((task.name,), (task.env_id,), (0,), (eval_onehot,), scale.eval_envs,
                                 task.max_tasks)
        # Eval envs are kept for the whole run (worker start-up is expensive); each evaluation
        # resets them with the same seed, so successive evaluations see the same episodes.
        self.envs: Dict[Tuple[str, str], object] = {}

    def _env(self, split: str, difficulty: str):
        if (split, difficulty) not in self.envs:
            self.envs[(split, difficulty)] = self.builder(self.layout, 10_000 + self.seed, split, difficulty)
        return self.envs[(split, difficulty)]

    def evaluate(self, model, env_steps: int, splits=("eval",), recorder=None) -> Dict[str, Dict]:
        """split -> protocol -> {difficulty: cell}; each split merged into eval.json."""
        out = {}
        model.eval()
        for split in splits:
            by_protocol = evaluate_protocols(model, lambda d, split=split: self._env(split, d),
                                             task_quotas(self.task, self.task.difficulty, self.scale.eval_episodes),
                                             seed=10_000 + self.seed, recorder=recorder,
                                             record_episodes=self.scale.eval_record_episodes)
            write_eval_json(self.run_dir.eval_json, env_steps, str(self.run_dir.checkpoint), split, by_protocol)
            out[split] = by_protocol
        model.train()
        return out

    def close(self) -> None:
        for env in self.envs.values():
            env.close()
        self.envs = {}


def eval_row(results: Dict[str, Dict]) -> Dict:
    """metrics.jsonl keys of an evaluation (split -> protocol -> cells):
    eval/<split>/<difficulty>/<metric> for sampled actions, ..._deterministic for the action mean."""
    row = {}
    for split, by_protocol in results.items():
        for d, m in by_protocol[STOCHASTIC].items():
            row.update({f"eval/{split}/{d}/{n}": v for n, v in m.items()})
            det = by_protocol.get(DETERMINISTIC, {}).get(d, {})
            row.update({f"eval/{split}/{d}/{n}_deterministic": v for n, v in det.items() if n != "episodes"})
    return row
