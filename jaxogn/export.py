"""Export the deterministic evaluation policy of one seed for use outside JAX.

    export_policy("runs/td3-amelpredsto-paper", "onnx", "policy.onnx", seed=0)
    export_policy("runs/td3-amelpredsto-paper/checkpoints/50", "npz", "policy.npz")

The policy is what ``Agent.act(..., explore=False)`` computes: the online encoder
(AmelPredDet/SPR: LayerNorm-tanh latent; AmelPredSto: ``tanh(mu)``; Ni: the ELU MLP;
vanilla agents: none), then TD3's actor, SAC's ``tanh(mean)`` or DQN's greedy
``argmax`` of the Q-network. ``policy_graph`` turns an agent state into one flat list
of layers (dense, relu, leaky_relu, elu, tanh, layer_norm, argmax) over named float32
arrays; every format is written from that list:

- ``npz``: the arrays plus a JSON ``metadata`` string (layers, observation layout,
  action scaling, versions), run by ``jaxogn.export_numpy_loader`` (numpy only);
- ``onnx``: the same layers as ONNX operators (Gemm, Relu, LeakyRelu, Elu, Tanh,
  LayerNormalization, ArgMax; opset 17), the metadata in ``metadata_props``.

The ONNX graph is built with the ``onnx`` package's helper API rather than traced by
jax2onnx, whose releases pin ``orbax-checkpoint<0.11.37`` (jaxogn writes its
checkpoints with orbax 0.12).
"""

from __future__ import annotations

import importlib.util
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import jax
import numpy as np

from jaxogn.agents import Agent, AgentState
from jaxogn.env import EnvParams
from jaxogn.export_numpy_loader import forward
from jaxogn.task.params import DISCRETE_ACTIONS
from jaxogn.task.sensors import SENSOR_BORESIGHTS, SENSOR_NAMES

FORMATS = ("npz", "onnx")
FORMAT_VERSION = 1
ONNX_OPSET = 17
ONNX_IR_VERSION = 8


class ExportError(ValueError):
    """Bad export input (unknown format, seed out of range, existing output), one line."""


@dataclass
class PolicyGraph:
    """A policy as layers over named arrays.

    Attributes:
        layers: dicts with 'op' and the names of their arrays or constants; the first
            takes obs (N, obs_dim) float32, the last gives actions (N, 4) in [-1, 1]
            or, for DQN, indices (N,).
        weights: array name -> float32 array.
        meta: JSON-able metadata (see ``metadata``); ``meta['layers']`` is ``layers``.
    """

    layers: list[dict] = field(default_factory=list)
    weights: dict[str, np.ndarray] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)

    def add(self, op: str, **attrs) -> None:
        self.layers.append({"op": op, **attrs})

    def dense(self, path: str, p: dict, columns: int | None = None) -> None:
        """A Dense layer of flax params ``p`` (kernel (n, m), bias (m,)); ``columns``
        keeps the first outputs only (AmelPredSto's mu, SAC's mean)."""
        i = len(self.weights) // 2
        kernel, bias = np.asarray(p["kernel"], np.float32), np.asarray(p["bias"], np.float32)
        if columns is not None:
            kernel, bias = kernel[:, :columns], bias[:columns]
        self.weights[f"w{i}"] = np.ascontiguousarray(kernel)
        self.weights[f"b{i}"] = np.ascontiguousarray(bias)
        self.add("dense", kernel=f"w{i}", bias=f"b{i}", param=path, shape=list(kernel.shape))

    def layer_norm(self, path: str, p: dict, eps: float) -> None:
        i = sum(layer["op"] == "layer_norm" for layer in self.layers)
        self.weights[f"ln{i}_scale"] = np.asarray(p["scale"], np.float32)
        self.weights[f"ln{i}_bias"] = np.asarray(p["bias"], np.float32)
        self.add("layer_norm", scale=f"ln{i}_scale", bias=f"ln{i}_bias", eps=eps, param=path)

    def mlp(self, path: str, p: dict, activation: str, columns: int | None = None) -> None:
        """``jaxogn.nn.MLP``: Dense_0 .. Dense_{n-2} with ``activation``, then Dense_{n-1}."""
        n = len(p)
        for i in range(n):
            last = i == n - 1
            self.dense(f"{path}/Dense_{i}", p[f"Dense_{i}"], columns if last else None)
            if not last:
                self.add(activation)


def _layers(agent: Agent, params: dict) -> PolicyGraph:
    """Encoder and policy head of ``params`` (one seed's ``AgentState.params``), as
    the representation and the algorithm declare them (``export_encoder``,
    ``export_head``)."""
    params = jax.tree.map(lambda x: np.asarray(x, np.float32), jax.device_get(params))
    graph = PolicyGraph()
    agent.repr.export_encoder(graph, params["repr"].get("encoder", {}))
    agent.algo.export_head(graph, params)
    return graph


def numpy_policy(agent: Agent, state: AgentState):
    """The deterministic policy of ``state`` (one seed) as a NumPy function: obs
    (..., obs_dim) float32 -> actions (..., 4) float32 in [-1, 1] (DQN: (...,) indices).
    The forward pass is ``export_numpy_loader.forward``, as in an exported .npz."""
    graph = _layers(agent, state.params)
    return lambda obs: forward(graph.layers, graph.weights, obs)


# ------------------------------------------------------------------------- metadata


def observation_layout(env: EnvParams) -> list[dict]:
    """The observation's components in order (``jaxogn.task.sensors.observe``), each
    with its name, unit and how it is scaled; every component is then clipped to
    [-1, 1]. Frames: world z up; body x forward, y left, z up."""
    task = env.task
    lo, hi = [float(v) for v in task.area_low], [float(v) for v in task.area_high]
    pi, half = float(np.pi), float(np.pi / 2)
    area = "2 (p - area_low) / (area_high - area_low) - 1"
    out = [
        {"name": "roll", "unit": "rad", "scale": f"/ {pi}", "note": "ZYX Euler, body to world"},
        {"name": "pitch", "unit": "rad", "scale": f"/ {half}", "note": "ZYX Euler"},
        {"name": "yaw", "unit": "rad", "scale": f"/ {pi}", "note": "ZYX Euler, CCW from +x"},
        {"name": "omega_x", "unit": "rad/s", "scale": f"/ {pi}", "note": "body frame"},
        {"name": "omega_y", "unit": "rad/s", "scale": f"/ {half}", "note": "body frame"},
        {"name": "omega_z", "unit": "rad/s", "scale": f"/ {pi}", "note": "body frame"},
    ]
    out += [
        {"name": f"pos_{a}", "unit": "m", "scale": area, "area_low": lo[i], "area_high": hi[i]}
        for i, a in enumerate("xyz")
    ]
    out += [
        {"name": f"vel_{a}", "unit": "m/s", "scale": "none", "note": "world frame"} for a in "xyz"
    ]
    if env.observation == "tc":
        out.append(
            {
                "name": "target_bearing",
                "unit": "rad",
                "scale": f"/ {pi}",
                "note": "atan2(target_y - y, target_x - x), world frame",
            }
        )
        out += [
            {
                "name": f"target_{a}",
                "unit": "m",
                "scale": area,
                "area_low": lo[i],
                "area_high": hi[i],
            }
            for i, a in enumerate("xyz")
        ]
    elif env.observation == "ts":
        lam = float(task.sensor_lambda)
        out += [
            {
                "name": f"sensor_{name}",
                "unit": "1",
                "scale": "2 a - 1, a = lambda / (lambda + d) * max(0, b . u)",
                "boresight": [float(v) for v in SENSOR_BORESIGHTS[k]],
                "lambda_m": lam,
                "note": "u, d: unit vector and distance to the target in the yaw-aligned "
                "level frame",
            }
            for k, name in enumerate(SENSOR_NAMES)
        ]
    return out


def metadata(agent: Agent, env: EnvParams, method: str | None = None) -> dict:
    """What a user of the exported policy needs beside the weights (JSON-able)."""
    from jaxogn.version import __version__

    task = env.task
    scale = [float(v) for v in task.action_scale]
    action = {
        "type": env.action_type,
        "components": ["vx", "vy", "vz", "yaw_rate"],
        "frames": "vx, vy: body frame (yaw-aligned; x forward, y left); vz: world (up); "
        "yaw_rate: counter-clockwise seen from above",
        "scale": scale,
        "units": ["m/s", "m/s", "m/s", "rad/s"],
        "yaw_rate_deg_s": float(np.rad2deg(scale[3])),
        "command": "command = unit * scale, unit = clip(action, -1, 1)",
    }
    if env.discrete:
        action["table"] = DISCRETE_ACTIONS.tolist()
        action["command"] = "command = table[action] * scale"
    layout = observation_layout(env)
    algo, kind = agent.config.algo, agent.repr_config.kind
    return {
        "format": "jaxogn-policy",
        "format_version": FORMAT_VERSION,
        "jaxogn_version": __version__,
        "method": method or f"{algo}/{kind}",
        "algo": algo,
        "representation": kind,
        "observation": {
            "kind": env.observation,
            "dim": env.obs_dim,
            "builder": "jaxogn.task.sensors.observe",
            "clip": [-1.0, 1.0],
            "components": layout,
        },
        "action": action,
        "timing": {
            "control_period_s": float(env.control_period),
            "hold_periods": [env.k_min, env.k_max],
        },
    }


def policy_graph(
    agent: Agent, state: AgentState, env: EnvParams, method: str | None = None
) -> PolicyGraph:
    """The layers, weights and metadata of ``state``'s (one seed's) evaluation policy."""
    if agent.repr.obs_dim != env.obs_dim:
        raise ExportError(f"agent takes {agent.repr.obs_dim} inputs, env gives {env.obs_dim}")
    graph = _layers(agent, state.params)
    graph.meta = {**metadata(agent, env, method), "layers": graph.layers}
    return graph


# ------------------------------------------------------------------------- writers


def write_npz(graph: PolicyGraph, out) -> Path:
    """The arrays and a ``metadata`` JSON string, for ``export_numpy_loader``."""
    out = Path(out)
    with open(out, "wb") as f:  # an open file: numpy appends no .npz to the name
        np.savez(f, metadata=np.asarray(json.dumps(graph.meta)), **graph.weights)
    return out


def onnx_model(graph: PolicyGraph):
    """``onnx.ModelProto`` of the graph: input ``obs`` (batch, obs_dim) float32, output
    ``action`` (batch, 4) float32 or, for DQN, (batch,) int64; metadata_props hold the
    metadata (key ``jaxogn``: the whole JSON; ``method``, ``observation``,
    ``jaxogn_version``)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    nodes, x = [], "obs"
    for i, layer in enumerate(graph.layers):
        y, op = f"h{i}", layer["op"]
        if op == "dense":
            node = helper.make_node("Gemm", [x, layer["kernel"], layer["bias"]], [y])
        elif op == "layer_norm":
            inputs = [x, layer["scale"], layer["bias"]]
            node = helper.make_node(
                "LayerNormalization", inputs, [y], axis=-1, epsilon=layer["eps"]
            )
        elif op == "leaky_relu":
            node = helper.make_node("LeakyRelu", [x], [y], alpha=layer["slope"])
        elif op == "elu":
            node = helper.make_node("Elu", [x], [y], alpha=1.0)
        elif op == "argmax":
            node = helper.make_node("ArgMax", [x], [y], axis=-1, keepdims=0)
        else:
            node = helper.make_node({"relu": "Relu", "tanh": "Tanh"}[op], [x], [y])
        nodes.append(node)
        x = y
    nodes.append(helper.make_node("Identity", [x], ["action"]))
    meta = graph.meta
    obs = meta["observation"]
    discrete = graph.layers[-1]["op"] == "argmax"
    out_shape = ["batch"] if discrete else ["batch", 4]
    out_type = TensorProto.INT64 if discrete else TensorProto.FLOAT
    onnx_graph = helper.make_graph(
        nodes,
        "jaxogn_policy",
        [
            helper.make_tensor_value_info(
                "obs", TensorProto.FLOAT, ["batch", meta["observation"]["dim"]]
            )
        ],
        [helper.make_tensor_value_info("action", out_type, out_shape)],
        initializer=[numpy_helper.from_array(a, name) for name, a in graph.weights.items()],
    )
    model = helper.make_model(
        onnx_graph,
        opset_imports=[helper.make_opsetid("", ONNX_OPSET)],
        producer_name="jaxogn",
        producer_version=meta["jaxogn_version"],
        doc_string=f"{meta['method']} evaluation policy, observation {obs['kind']}",
    )
    model.ir_version = ONNX_IR_VERSION
    helper.set_model_props(
        model,
        {
            "jaxogn": json.dumps(meta),
            "method": meta["method"],
            "observation": obs["kind"],
            "jaxogn_version": meta["jaxogn_version"],
        },
    )
    onnx.checker.check_model(model)
    return model


def write_onnx(graph: PolicyGraph, out) -> Path:
    out = Path(out)
    out.write_bytes(onnx_model(graph).SerializeToString())
    return out


def export_agent(
    agent: Agent, state: AgentState, env: EnvParams, fmt: str, out, method: str | None = None
) -> Path:
    """Write the evaluation policy of ``state`` (one seed, no seed axis) as ``fmt``
    ('npz' or 'onnx') to ``out``; returns the path."""
    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    graph = policy_graph(agent, state, env, method)
    return write_npz(graph, out) if fmt == "npz" else write_onnx(graph, out)


# ------------------------------------------------------------------------- run dirs


def locate(run_dir_or_checkpoint) -> tuple[Path, int | None]:
    """(run directory, chunk or None for the latest) of ``RUN`` or ``RUN/checkpoints/N``."""
    path = Path(run_dir_or_checkpoint)
    chunk = None
    if path.parent.name == "checkpoints":
        if not path.name.isdigit():
            raise ExportError(f"{path}: a checkpoint is RUN/checkpoints/<chunk number>")
        if not path.is_dir():
            raise ExportError(f"{path}: no such checkpoint")
        chunk, path = int(path.name), path.parent.parent
    if not (path / "config.json").exists():
        raise ExportError(
            f"{run_dir_or_checkpoint}: not a run directory or checkpoint (no config.json)"
        )
    return path, chunk


def check_writable(out: Path) -> None:
    """``ExportError`` unless ``out``'s folder exists and this user may write in it."""
    folder = out.parent
    if not folder.is_dir():
        raise ExportError(f"cannot write {out}: {folder} is not a folder")
    if not os.access(folder, os.W_OK):
        raise ExportError(f"cannot write {out}: {folder} is read-only; choose another --out")


def export_policy(
    run_dir_or_checkpoint, fmt: str, out, seed: int = 0, *, force: bool = False
) -> Path:
    """Export seed ``seed``'s evaluation policy from a run directory (its latest
    checkpoint) or ``RUN/checkpoints/N`` as ``fmt`` ('npz' or 'onnx') to ``out``.

    Every check (format, output, run, seed) runs before the checkpoint is loaded;
    raises ``ExportError`` (or ``FileNotFoundError`` for a run without checkpoints).
    """
    from jaxogn.experiment import runner
    from jaxogn.experiment.rundir import read_config

    if fmt not in FORMATS:
        raise ExportError(f"unknown format {fmt!r}; choose one of {', '.join(FORMATS)}")
    out = Path(out)
    if out.exists() and not force:
        raise ExportError(f"{out} exists; pass --force to overwrite it")
    check_writable(out)
    if fmt == "onnx" and importlib.util.find_spec("onnx") is None:
        raise ExportError(
            "--format onnx needs the onnx package: pip install 'jaxogn[export]' "
            "(or use --format npz, which needs NumPy only)"
        )
    run_dir, chunk = locate(run_dir_or_checkpoint)
    config = read_config(run_dir / "config.json")
    if config.env != "ogn":
        raise ExportError(
            f"{run_dir}: a {config.env} run; export writes OGN policies (their metadata "
            "maps observations and actions to the Crazyflie)"
        )
    seeds = config.num_seeds
    if not 0 <= seed < seeds:
        raise ExportError(f"seed {seed} is out of range: the run has seeds 0..{seeds - 1}")
    trainer, state, _ = runner.restore(run_dir, chunk, devices=1)
    agent_state = jax.tree.map(lambda x: np.asarray(x[seed]), state.seeds.agent)
    try:
        return export_agent(
            trainer.agent, agent_state, trainer.env, fmt, out, trainer.config.method
        )
    except OSError as e:
        raise ExportError(f"cannot write {out} ({e.strerror or type(e).__name__})") from None
