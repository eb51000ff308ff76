"""Run folders, resumable training state and clean interruption, shared by the training scripts.

* `new_run_dir`: the folder of a new run; a folder that already holds a run is refused
  (unless overwritten on purpose), and two runs started in the same second get two folders.
* `load_state` and `resumed_args`: a `--resume` is validated before anything is written,
  and the resumed run keeps the settings that define it.
* `StopSignal`: SIGINT (Ctrl-C) and SIGTERM ask the training loop to stop after the
  current iteration, so that the script saves its state and exits non-zero.
"""

from __future__ import annotations

import dataclasses
import glob
import os
import signal

import torch

# Files that mark a folder as holding a run (written by the training scripts).
RUN_FILES = ("state.pt", "attacker.pt", "eval.json", "policy.pt", "policy_agent0.pt", "policy_agent1.pt")
EVENTS = "events.out.tfevents.*"


class RunError(ValueError):
    """A bad run folder or resume; the message is one line meant for the user."""


def holds_run(path: str) -> bool:
    return any(os.path.exists(os.path.join(path, f)) for f in RUN_FILES) or bool(glob.glob(os.path.join(path, EVENTS)))


def new_run_dir(run_dir: str | None, default: str, overwrite: bool = False) -> str:
    """Create the folder of a new run and return it.

    run_dir None: `default`, or `default-2`, `default-3`, ... if taken (created atomically,
    so concurrent runs never share one). An explicit run_dir that holds a run is refused,
    unless `overwrite`: then that run's files are deleted first, so no curves interleave.
    """
    if run_dir is None:
        for k in range(1, 1000):
            path = default if k == 1 else f"{default}-{k}"
            try:
                os.makedirs(path)
                return path
            except FileExistsError:
                continue
        raise RunError(f"{default}: 999 runs of that name exist already")
    if holds_run(run_dir):
        if not overwrite:
            raise RunError(
                f"{run_dir} already holds a run: continue it with --resume {os.path.join(run_dir, 'state.pt')}, "
                "or pass --overwrite to delete it and start again"
            )
        for f in [os.path.join(run_dir, f) for f in RUN_FILES] + glob.glob(os.path.join(run_dir, EVENTS)):
            if os.path.exists(f):
                os.remove(f)
    os.makedirs(run_dir, exist_ok=True)
    return run_dir


def load_state(path: str, script: str) -> dict:
    """The training state of `script` saved at `path`, or a RunError saying what `path` is instead."""
    if not os.path.isfile(path):
        raise RunError(f"--resume {path}: no such file")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # a text file, a truncated file, a pickle payload
        raise RunError(f"--resume {path}: not a training state ({type(e).__name__}: {str(e).splitlines()[0][:200]})")
    if not isinstance(state, dict) or not isinstance(state.get("args"), dict) or "script" not in state:
        what = (
            "a policy checkpoint (those go to --opponent)"
            if isinstance(state, dict) and "state_dict" in state
            else "not a training state"
        )
        if (
            isinstance(state, dict) and "global_step" in state and "iteration" in state
        ):  # written before states kept their settings
            what = (
                "a training state from before states recorded their script and arguments: "
                "its settings cannot be checked, so it cannot be resumed safely; start the run again"
            )
        raise RunError(f"--resume {path}: {what}")
    if state["script"] != script:
        raise RunError(f"--resume {path}: a state of {state['script']}, not of {script}")
    return state


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def resumed_args(args_cls, saved: dict, mutable: tuple[str, ...], parse) -> object:
    """The arguments of a resumed run: the saved ones, with what the command line gives on top.

    `parse(default)` parses the command line over a default Args instance (tyro.cli). A given
    value that differs from the saved one is refused, except for the fields in `mutable`;
    `total_timesteps` may only grow. Where the run is (`resume`, `run_dir`) comes from the
    command line only, so that a run folder that was moved, or is named from another working
    directory, still resumes.
    """
    fields = {f.name for f in dataclasses.fields(args_cls)}
    args = parse(args_cls(**{k: v for k, v in saved.items() if k in fields and k not in ("resume", "run_dir")}))
    for k in sorted(fields):
        if k in mutable or k not in saved:
            continue
        v, s = getattr(args, k), saved[k]
        if (list(v) if isinstance(v, tuple) else v) != (list(s) if isinstance(s, tuple) else s):
            raise RunError(
                f"{flag(k)} {v} differs from the resumed run's {s}: a resumed run keeps the settings that define it"
            )
    if args.total_timesteps < saved["total_timesteps"]:
        raise RunError(
            f"--total-timesteps {args.total_timesteps} is below the resumed run's {saved['total_timesteps']}: "
            "a resumed run can only be made longer"
        )
    return args


class StopSignal:
    """SIGINT and SIGTERM set `signum`; the loop checks it after each iteration. A second
    SIGINT stops at once (KeyboardInterrupt), for a user who cannot wait for the iteration."""

    def __init__(self):
        self.signum = None
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handle)

    def _handle(self, signum, frame):
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.signum = signum
        print(f"{signal.Signals(signum).name}: stopping after this iteration, saving first", flush=True)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum  # the shell's convention: 130 for SIGINT, 143 for SIGTERM
