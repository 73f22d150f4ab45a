"""A ``train.rllib_ppo`` run as data: its flags (:class:`Args`), the layout of its folder, and the
Ray address it joins, checked before Ray starts (:func:`check_address`).

Both ``train.rllib_ppo`` (which writes runs) and ``train.rllib_policy`` (which reads them back)
import this module, and it imports neither: it needs no Ray.
"""

from __future__ import annotations

import os
import re
import socket
import sys
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field

from .cli import task_field

#: The one RLModule every robot maps to (parameter sharing).
MODULE_ID = "shared"
#: ``<out>/checkpoints/`` holds one folder per checkpoint and, in LAST_NAME, the name of the newest.
CHECKPOINTS = "checkpoints"
LAST_NAME = "last.json"
#: Written into each checkpoint folder beside RLlib's files: its iteration and step counts.
PROGRESS_NAME = "vs_formation_progress.json"
#: RLlib's marker file of an algorithm checkpoint.
RLLIB_MARKER = "rllib_checkpoint.json"


@dataclass
class Args:
    """Training arguments of ``train.rllib_ppo`` (each is a ``--flag``)."""

    scenario: str = "random_medium_train"
    """Training scenario: a name, a TOML file, or random_<level>_train (a new field per episode)."""
    total_timesteps: int = 3_000_000
    """Agent-steps in total (one step of one robot; an env-step of N robots is N agent-steps)."""
    num_env_runners: int = 2
    """RLlib EnvRunner actors (one process and one CPU each); 0 samples in this process."""
    num_envs_per_runner: int = 1
    """Formations each env runner steps together (its module sees one batch of all their robots)."""
    address: str | None = None
    """Ray cluster to join: 'auto' (the cluster this machine joined with `ray start`), 'HOST:PORT'
    or 'ray://HOST:10001' (Ray Client); 'local' or none: start a local Ray on this machine's cores."""
    connect_timeout: float = 15.0
    """Seconds a cluster given by --address has to answer (a plain TCP connection first, then Ray's
    own) before the run gives up with one line; (0, 300]."""
    # the task flags: their defaults (the training recipe's or the env options'), ranges and help are train.cli's
    residual_scale: float = task_field("residual_scale")
    decision_period: int = task_field("decision_period")
    dt: float = task_field("dt")
    include_c1_action: bool = task_field("include_c1_action")
    shield_clearance: float = task_field("shield_clearance")
    lr: float = 3e-4
    """Adam learning rate."""
    gamma: float = 0.995
    """Discount factor (per decision)."""
    gae_lambda: float = 0.95
    """GAE lambda."""
    clip_param: float = 0.2
    """PPO clip range."""
    entropy_coeff: float = 0.0
    """Entropy bonus."""
    train_batch_size: int = 6144
    """Agent-steps sampled per iteration (over all env runners)."""
    minibatch_size: int = 1024
    """Agent-steps per SGD minibatch."""
    num_epochs: int = 5
    """Passes over each batch."""
    log_std_init: float = -2.0
    """Initial log standard deviation of the Gaussian policy (small: start near C1)."""
    net_arch: list = field(default_factory=lambda: [128, 128])
    """Hidden layers of the actor and of the critic."""
    seed: int = 0
    """Seed of the envs (each env runner's env gets its own stream) and of torch."""
    checkpoint_freq: int = 10
    """Iterations between checkpoints (one is always written at the end)."""
    out: str = "runs/rllib_ppo"
    """Output folder."""
    resume: bool = False
    """Continue from the last checkpoint in --out (the task and PPO flags must match its config.json)."""
    force: bool = False
    """Start afresh in an --out that holds a run (its checkpoints are deleted)."""
    torch_threads: int = 1
    """Torch threads in this process and in each env runner (1: the nets are small and cores are shared)."""

    @property
    def action_mode(self) -> str:
        """Always residual, so no flag: the actor's last layer starts at zero, and the first policy is C1."""
        return "residual"

    @property
    def centralised(self) -> bool:
        """Always per-robot slots (what ``train.residual_ppo.evaluate_model`` asks)."""
        return False


def args_from_config(config: dict) -> Args:
    """The :class:`Args` of a saved ``config.json`` (keys it does not know are left out)."""
    return Args(**{k: v for k, v in config.items() if k in Args.__dataclass_fields__})


# ---- the Ray address, checked without Ray ---------------------------------------------------------
#: 'auto', 'local', 'HOST:PORT' or 'ray://HOST:PORT'
_ADDRESS = re.compile(r"^(?:auto|local|(?P<client>ray://)?(?P<host>[A-Za-z0-9_.\-]+):(?P<port>\d{1,5}))$")
#: What to do when no cluster answers, said at the end of each such error.
_START_ONE = "start one with `ray start --head` (on its head machine), or leave --address out for a local Ray"


@dataclass(frozen=True)
class RayAddress:
    """A parsed ``--address``: ``kind`` 'local' (start a Ray on this machine), 'auto' (the cluster
    this machine joined), 'gcs' (``HOST:PORT``, a cluster's head) or 'client' (``ray://HOST:PORT``,
    Ray Client); ``text`` as given."""

    kind: str
    text: str
    host: str = ""
    port: int = 0


def parse_address(text: str | None, label: str = "--address") -> RayAddress:
    """``--address`` (None: local) as a :class:`RayAddress`: a ValueError naming ``label`` and what
    is allowed for anything else, a port out of 1-65535, or a port after 'local' or 'auto'."""
    if text is None or text in ("local", "auto"):
        return RayAddress(text or "local", text or "local")
    m = _ADDRESS.match(text) if isinstance(text, str) else None
    if m is None:
        raise ValueError(f"{label} must be 'auto', 'local', 'HOST:PORT' or 'ray://HOST:PORT', got {text!r}")
    host, port = m["host"], int(m["port"])
    if host in ("local", "auto"):
        raise ValueError(f"{label} {text!r}: {host!r} takes no port; a cluster's address is HOST:PORT")
    if not 1 <= port <= 65535:
        raise ValueError(f"{label} {text!r}: the port must be in 1-65535, got {port}")
    return RayAddress("client" if m["client"] else "gcs", text, host, port)


def ray_address_file(environ: Mapping[str, str] | None = None) -> str:
    """Where ``ray start`` records the address of the cluster this machine joined, as Ray reads it
    for 'auto': ``ray_current_cluster`` in Ray's temporary folder (``$RAY_TMPDIR/ray``, on Linux
    ``$TMPDIR/ray``, else ``/tmp/ray``)."""
    env = os.environ if environ is None else environ
    base = env.get("RAY_TMPDIR") or (env.get("TMPDIR") if sys.platform.startswith("linux") else None) or "/tmp"
    return os.path.join(base, "ray", "ray_current_cluster")


def auto_address(environ: Mapping[str, str] | None = None) -> tuple[str, str] | None:
    """The cluster 'auto' means, as Ray finds it: ``(address, where it was found)`` from
    ``RAY_ADDRESS``, else from :func:`ray_address_file`, else None. (Ray falls back on any local
    process that looks like a cluster's head, found by scanning processes; this reads no processes.)"""
    env = os.environ if environ is None else environ
    given = env.get("RAY_ADDRESS", "")
    if given and given != "auto":
        return given, "RAY_ADDRESS"
    path = ray_address_file(env)
    try:
        with open(path, encoding="utf-8") as fh:
            found = fh.read().strip()
    except OSError:
        return None
    return (found, path) if found else None


def probe(host: str, port: int, timeout: float) -> str | None:
    """Whether something at ``host:port`` accepts a TCP connection within ``timeout`` seconds, name
    lookup included: None if it does, else why not in a few words ('connection refused', 'no answer
    within 15 s', "cannot resolve host 'x'")."""
    said: list[str | None] = []

    def attempt() -> None:
        try:
            with socket.create_connection((host, port), timeout=timeout):
                said.append(None)
        except socket.gaierror:
            said.append(f"cannot resolve host {host!r}")
        except TimeoutError:
            said.append(f"no answer within {timeout:g} s")
        except OSError as exc:
            said.append((exc.strerror or str(exc)).lower())

    worker = threading.Thread(target=attempt, daemon=True)  # a name lookup takes no timeout of its own
    worker.start()
    worker.join(timeout)
    return said[0] if said else f"no answer within {timeout:g} s"


def check_address(text: str | None, timeout: float, environ: Mapping[str, str] | None = None) -> str | None:
    """``--address`` checked before Ray starts, every wait bounded by ``timeout`` seconds: the address
    to give ``ray.init`` (None: start a local Ray), or a ValueError of one line naming the address,
    why nothing answers there and what to run. 'auto' is resolved as Ray resolves it
    (:func:`auto_address`); a cluster's address must accept a TCP connection (:func:`probe`)."""
    address = parse_address(text)
    if address.kind == "local":
        return None
    label = f"--address {address.text}"
    if address.kind == "auto":
        found = auto_address(environ)
        if found is None:
            where = ray_address_file(environ)
            raise ValueError(f"{label}: no Ray cluster on this machine (no RAY_ADDRESS, no {where}); {_START_ONE}")
        resolved, source = found
        address = parse_address(resolved, label=f"{label} (from {source})")
        label += f" ({address.text}, from {source})"
    why = probe(address.host, address.port, timeout)
    if why is not None:
        raise ValueError(f"{label}: {why}: no Ray cluster answers there; {_START_ONE}")
    return address.text


def exit_after(seconds: float, line: str):
    """A watchdog for a call that may wait without end (``ray.init`` on an address that answers but
    is no Ray cluster): after ``seconds`` it prints ``line`` to stderr and ends the process with exit
    code 2. Returns the timer; ``cancel()`` it once the call is back."""

    def expire() -> None:
        print(line, file=sys.stderr, flush=True)
        os._exit(2)

    timer = threading.Timer(seconds, expire)
    timer.daemon = True
    timer.start()
    return timer
