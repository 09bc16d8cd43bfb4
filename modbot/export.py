"""A trained policy as a file that runs without the training stack: ONNX (or TorchScript) for one design.

The modular policy is one set of networks for every design; a robot runs one design. ``export_policy`` fixes the
design's graph (which ports hold which module types), traces the policy's own evaluation-mode step over it, and
writes a graph whose inputs and outputs are plain arrays:

- ``observation`` ``(1, O)``: the body's roll, pitch, wx, wy, wz (and yaw, for a policy that observes its
  heading), then each module's state in port order (leg: hip, shoulder, knee angles and their velocities; wheel:
  steer angle, steer velocity, drive velocity);
- ``heightmap`` ``(1, 21, 21)``: terrain height minus body z, m, on the heading-aligned grid;
- ``hidden_<type>`` for each module type the design has: the recurrent state, zeros after a reset, fed back from
  ``hidden_<type>_out`` at the next step (the runtime carries them; their contents are opaque);
- outputs ``action`` ``(1, A)``: the mean action in [-1, 1] per joint (design action order), and the hidden outputs.

Everything a caller needs to build the inputs and read the outputs is recorded in the file (ONNX
``metadata_props``, TorchScript extra file ``modbot.json``; see :func:`export_metadata`): the observation layout
and which entries of modbot's state vector it takes, the action layout and the scale from an action to a velocity
target (each joint's max speed, rad/s), the heightmap grid, the recurrent inputs, the control period and the
one-step observation latency the policy was trained with. ``modbot.runtime`` reads it back with numpy and
onnxruntime only.
"""

from __future__ import annotations

import hashlib
import io
import json
import warnings
from pathlib import Path

import torch
from torch import Tensor, nn

from modbot import files
from modbot import __version__
from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.learn import ModularPolicy, Observation
from modbot.learn.export_form import export_form
from modbot.learn.graph import LIMB_TYPES, compile_batch, compile_design
from modbot.sim.layout import ACTION_FIELDS, BODY_OBS, BODY_STATE, CONTROL_DT, STATE_FIELDS
from modbot.terrain import HEIGHTMAP_EXTENT, HEIGHTMAP_POINTS
from modbot.learn.policy_file import check_design, load_policy_file
from modbot.learn.torque import TorqueEstimator

EXPORT_FORMAT = "modbot-export/1"
FORMATS = {".onnx": "onnx", ".ts": "torchscript"}
ONNX_OPSET = 17
HEIGHTMAP_SHAPE = (1, HEIGHTMAP_POINTS, HEIGHTMAP_POINTS)


def body_observation(policy: ModularPolicy) -> tuple[str, ...]:
    """The body's entries of the exported observation: ``BODY_OBS``, then the yaw for a policy that observes its
    heading (``policy.observe_heading``; the graph takes its sine and cosine, so any wrapping will do)."""
    return BODY_OBS + (("yaw",) if policy.config.observe_heading else ())


def _observation_columns(design: Design, body_entries: int) -> dict[str, Tensor]:
    """Per limb type, ``(n_type, width)`` positions of its modules' entries in the observation vector.

    The observation is the state with only ``body_entries`` of the body's entries, so module entries sit
    ``len(BODY_STATE) - body_entries`` places earlier than in the state."""
    g = compile_design(design)
    shift = len(BODY_STATE) - body_entries
    return {t: g.state_index[t] - shift for t in LIMB_TYPES if g.count(t) > 0}


class DesignPolicy(nn.Module):
    """``ModularPolicy`` in evaluation mode over one design's graph at batch 1, on plain arrays (traceable).

    ``policy.distribution`` itself runs inside: the export traces the policy's own code, not a copy of it. With a
    ``torque`` estimator (``modbot train-torque``), the graph also gives each joint's feed-forward torque for the
    action it returns, the estimator's recurrent state as more inputs and outputs (``torque_hidden_*``)."""

    def __init__(self, policy: ModularPolicy, design: Design, torque: TorqueEstimator | None = None):
        super().__init__()
        self.policy = policy.eval()
        self.torque = torque.eval() if torque is not None else None
        self.design = design
        self.graph = compile_batch([design], 1)
        self.limbs = [t for t in LIMB_TYPES if self.graph.rows[t] > 0]
        self.body_fields = body_observation(policy)
        for t, cols in _observation_columns(design, len(self.body_fields)).items():
            self.register_buffer(f"columns_{t}", cols.reshape(-1), persistent=False)
        self.widths = {t: len(STATE_FIELDS[t]) for t in LIMB_TYPES}

    @property
    def hidden_shapes(self) -> dict[str, tuple[int, int]]:
        """The recurrent inputs: ``{name: (rows, size)}`` for the body and each module type present (a mirror
        policy's as its network runs them: the rows, then their mirror's)."""
        rows = {"body": 1, **{t: self.graph.rows[t] for t in self.limbs}}
        copies = 2 if self.policy.config.mirror else 1
        out = {f"hidden_{t}": (copies * n, self.policy.net.hidden_size) for t, n in rows.items()}
        if self.torque is not None:
            out |= {f"torque_hidden_{t}": (n, self.torque.net.hidden_size) for t, n in rows.items()}
        return out

    def example_inputs(self) -> tuple[Tensor, ...]:
        dtype = next(self.policy.parameters()).dtype
        size = len(self.body_fields) + sum(self.graph.rows[t] * self.widths[t] for t in self.limbs)
        obs = torch.zeros(1, size, dtype=dtype)
        return (obs, torch.zeros(HEIGHTMAP_SHAPE, dtype=dtype),
                *(torch.zeros(s, dtype=dtype) for s in self.hidden_shapes.values()))

    def _hidden(self, values: tuple[Tensor, ...], size: int, like: Tensor) -> dict[str, Tensor]:
        h = dict(zip(["body", *self.limbs], values))
        return h | {t: like.new_zeros((0, size)) for t in LIMB_TYPES if t not in self.limbs}

    def forward(self, observation: Tensor, heightmap: Tensor, *hidden: Tensor) -> tuple[Tensor, ...]:
        nodes = {"body": observation[:, :len(BODY_OBS)]}
        heading = observation[:, len(BODY_OBS)] if self.policy.config.observe_heading else None
        for t in LIMB_TYPES:
            if t in self.limbs:
                cols = getattr(self, f"columns_{t}")
                nodes[t] = observation.index_select(1, cols).reshape(-1, self.widths[t])
            else:
                nodes[t] = observation.new_zeros((0, self.widths[t]))
        n = 1 + len(self.limbs)
        h_in = self._hidden(hidden[:n], self.policy.net.hidden_size, observation)
        mean, _, h_out = self.policy.distribution(Observation(self.graph, nodes, heightmap, heading), h_in,
                                                  stacked_hidden=True)
        outputs = [self.graph.unpack_action(mean)[0], h_out["body"], *(h_out[t] for t in self.limbs)]
        if self.torque is not None:
            th_in = self._hidden(hidden[n:], self.torque.net.hidden_size, observation)
            fraction, th_out = self.torque(self.graph, nodes, heightmap, mean, th_in)
            outputs.insert(1, self.graph.unpack_action(self.torque.newton_metres(fraction))[0])
            outputs += [th_out["body"], *(th_out[t] for t in self.limbs)]
        return tuple(outputs)


def export_metadata(module: DesignPolicy, source: dict) -> dict[str, str]:
    """The layout a runtime needs, as ``{key: JSON text}`` (ONNX metadata values are strings)."""
    design = module.design
    g = compile_design(design)
    body_fields = module.body_fields
    obs_fields = [f"body.{f}" for f in body_fields]
    state_index = [BODY_STATE.index(f) for f in body_fields]
    action_fields, scale = [], []
    for node in design.modules:
        fields = STATE_FIELDS[node.type]
        obs_fields += [f"port{node.port}.{node.type}.{f}" for f in fields]
        joints = CATALOG.leg.joints if node.type == "leg" else CATALOG.wheel.joints
        action_fields += [f"port{node.port}.{node.type}.{f}" for f in ACTION_FIELDS[node.type]]
        scale += [float(j.max_speed) for j in joints]
    for node in design.modules:
        sl = g.layout.state_slices[node.index]
        state_index += list(range(sl.start, sl.stop))
    state_fields = [f"body.{f}" for f in BODY_STATE] + obs_fields[len(body_fields):]
    hidden = {name: list(s) for name, s in module.hidden_shapes.items()}
    dtype = str(next(module.policy.parameters()).dtype).removeprefix("torch.")
    meta = {
        "modbot.format": EXPORT_FORMAT,
        "modbot.design": design.to_string(),
        "modbot.observation_layout": {
            "input": "observation", "shape": [1, len(obs_fields)], "dtype": dtype, "fields": obs_fields,
            "units": "rad, rad/s (angles relative to each joint's zero, body roll/pitch from the world's ZYX Euler "
                     "angles, angular velocity in the body frame as an IMU measures it"
                     + (", body yaw: the heading error from the course's +x, as a compass gives it" if
                        len(body_fields) > len(BODY_OBS) else "") + ")",
            "from_state": state_index, "state_fields": state_fields},
        "modbot.heightmap": {
            "input": "heightmap", "shape": list(HEIGHTMAP_SHAPE), "dtype": dtype, "points": HEIGHTMAP_POINTS,
            "extent_m": HEIGHTMAP_EXTENT, "value": "terrain height minus body z, m",
            "grid": "[i, j] at body-frame offset (x, y) = (-extent/2 + i*spacing, -extent/2 + j*spacing), x forward, "
                    "y left, aligned with the body's heading (yaw only)"},
        "modbot.action_layout": {
            "output": "action", "shape": [1, len(action_fields)], "fields": action_fields, "range": [-1.0, 1.0],
            "scale_rad_s": scale, "velocity_target": "action * scale_rad_s (rad/s per joint)"},
        **({"modbot.torque_layout": {
            "output": "torque", "shape": [1, len(action_fields)], "fields": action_fields, "unit": "N·m",
            "meaning": "feed-forward torque each joint needs to track the velocity target of this step's action "
                       "(the torque estimator of modbot train-torque)"}} if module.torque is not None else {}),
        "modbot.recurrent_state": {"inputs": hidden, "outputs": {f"{k}_out": v for k, v in hidden.items()},
                                   "dtype": dtype,
                                   "initial": "zeros", "reset": "set every hidden input to zeros"},
        "modbot.control": {"control_dt_s": source.get("control_dt", CONTROL_DT), "rate_hz":
                           round(1 / source.get("control_dt", CONTROL_DT), 6), "latency_steps": 1,
                           "latency": "trained on the observation of the previous control step (the first step "
                                      "after a reset uses the current one)"},
        "modbot.source": {k: v for k, v in source.items() if k != "control_dt"} | {"modbot_version": __version__},
    }
    return {k: v if isinstance(v, str) else json.dumps(v) for k, v in meta.items()}


def _names(module: DesignPolicy) -> tuple[list[str], list[str]]:
    hidden = list(module.hidden_shapes)
    torque = ["torque"] if module.torque is not None else []
    return ["observation", "heightmap", *hidden], ["action", *torque, *(f"{h}_out" for h in hidden)]


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _atomic_write(data: bytes, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    files.write_bytes(path, data)


def output_format(path: str | Path, fmt: str | None = None) -> str:
    """``onnx`` or ``torchscript``, from ``fmt`` or the file suffix (``.onnx``, ``.ts``)."""
    if fmt is not None:
        if fmt not in FORMATS.values():
            raise ValueError(f"--format {fmt!r}: expected one of {', '.join(FORMATS.values())}")
        return fmt
    suffix = Path(path).suffix
    if suffix not in FORMATS:
        raise ValueError(f"output {path}: the suffix {suffix or '(none)'!r} names no format; use "
                         f"{' or '.join(FORMATS)} (or --format)")
    return FORMATS[suffix]


def load_design_policy(checkpoint: str | Path, design: Design) -> tuple[DesignPolicy, dict]:
    """The checkpoint's policy over ``design`` and a description of the source (name, digest, training)."""
    path = Path(checkpoint)
    data = load_policy_file(path)
    check_design(data, design, path)
    policy = ModularPolicy.from_checkpoint(data["policy"])
    torque = (TorqueEstimator.from_checkpoint(data["torque_estimator"]) if "torque_estimator" in data else None)
    source = {"checkpoint": path.name, "checkpoint_sha256": _file_digest(path),
              "trained_designs": list(data.get("designs", [])), "trained_terrains": list(data.get("terrains", [])),
              "control_dt": data.get("config", {}).get("sim", {}).get("control_dt", CONTROL_DT)}
    source["torque_estimator"] = torque is not None
    return DesignPolicy(export_form(policy), design, export_form(torque) if torque is not None else None), source


def export_policy(checkpoint: str | Path, design: Design, output: str | Path, fmt: str | None = None) -> dict:
    """Write ``output`` (atomically) and return a summary (format, sizes, metadata)."""
    output = Path(output)
    fmt = output_format(output, fmt)
    module, source = load_design_policy(checkpoint, design)
    meta = export_metadata(module, source)
    inputs = module.example_inputs()
    names_in, names_out = _names(module)
    with torch.no_grad(), warnings.catch_warnings():
        # The tracer warns that shapes and the graph's index lists become constants: they are, by design.
        warnings.simplefilter("ignore")
        if fmt == "onnx":
            data = _onnx_bytes(module, inputs, names_in, names_out, meta)
        else:
            traced = torch.jit.trace(module, inputs, check_trace=False)
            buffer = io.BytesIO()
            torch.jit.save(traced, buffer, _extra_files={"modbot.json": json.dumps(meta)})
            data = buffer.getvalue()
    _atomic_write(data, output)
    return {"output": str(output), "format": fmt, "bytes": len(data), "design": design.to_string(),
            "inputs": {n: list(x.shape) for n, x in zip(names_in, inputs)}, "outputs": names_out,
            "metadata_keys": sorted(meta)}


def _onnx_bytes(module: DesignPolicy, inputs: tuple[Tensor, ...], names_in: list[str], names_out: list[str],
                meta: dict[str, str]) -> bytes:
    import onnx

    buffer = io.BytesIO()
    # The TorchScript-based exporter: it needs no extra package, and the traced step has no control flow.
    torch.onnx.export(module, inputs, buffer, input_names=names_in, output_names=names_out, opset_version=ONNX_OPSET,
                      do_constant_folding=True, dynamo=False)
    model = onnx.load_from_string(buffer.getvalue())
    model.doc_string = (f"modbot policy for design {module.design.to_string()} "
                        f"(see the modbot.* metadata for the input and output layout)")
    model.producer_name, model.producer_version = "modbot", __version__
    del model.metadata_props[:]
    for key, value in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    return model.SerializeToString()

