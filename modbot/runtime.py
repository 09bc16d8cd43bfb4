"""Run an exported modbot policy (``modbot export CKPT --design D -o policy.onnx``) with numpy and onnxruntime only.

This file imports nothing else (no torch, nothing else from modbot), so it can be copied onto a robot's computer
beside ``policy.onnx``::

    from runtime import OnnxPolicy          # or: from modbot.runtime import OnnxPolicy

    policy = OnnxPolicy("policy.onnx")      # one thread by default
    policy.reset()                          # at the start of every run: zero recurrent state, no past reading
    while running:                          # at policy.control_hz (12 Hz)
        targets = policy.step(state, heightmap)           # joint velocity targets, rad/s, design action order
        # or, without odometry: policy.step_observation(observation, heightmap)

With a torque estimator in the file (``modbot train-torque``), each step also leaves the joints' feed-forward
torques (N·m) for those targets in ``policy.last_torque``.

``state`` is modbot's state vector for the design (``policy.state_fields``; only the ``observation_fields`` are
read, so x, y, z, yaw and the linear velocity may be zeros), ``observation`` those fields alone, ``heightmap``
the 21 × 21 grid of terrain height minus body z (m) around the body, aligned with its heading. The policy was trained
with a one-step latency: by default each step acts on the reading handed over at the previous step (the first
after a reset on its own), as modbot's simulator does; pass ``latency=False`` if your readings already arrive a
control period late.
"""

from __future__ import annotations

import json

import numpy as np
import onnxruntime as ort

EXPORT_FORMAT = "modbot-export/1"


class ExportedPolicyError(ValueError):
    """An exported file or an input the runtime cannot use; the message says which and what it expects."""


class OnnxPolicy:
    """One design's exported policy with its recurrent state and the one-step observation latency."""

    def __init__(self, path: str, threads: int = 1, latency: bool = True):
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        if meta.get("modbot.format") != EXPORT_FORMAT:
            raise ExportedPolicyError(f"{path}: not a modbot export (modbot.format {meta.get('modbot.format')!r}, "
                                f"expected {EXPORT_FORMAT!r})")
        self._dtypes = {i.name: np.float64 if i.type == "tensor(double)" else np.float32
                        for i in self.session.get_inputs()}
        self.metadata = {k: (v if k in ("modbot.format", "modbot.design") else json.loads(v)) for k, v in meta.items()
                         if k.startswith("modbot.")}
        obs, act = self.metadata["modbot.observation_layout"], self.metadata["modbot.action_layout"]
        self.design: str = self.metadata["modbot.design"]
        self.observation_fields: list[str] = obs["fields"]
        self.state_fields: list[str] = obs["state_fields"]
        self.action_fields: list[str] = act["fields"]
        self.scale = np.asarray(act["scale_rad_s"], dtype=np.float64)
        self._from_state = np.asarray(obs["from_state"], dtype=np.intp)
        control = self.metadata["modbot.control"]
        self.control_dt: float = control["control_dt_s"]
        self.control_hz: float = control["rate_hz"]
        self.latency = bool(latency) and control["latency_steps"] > 0
        hidden = self.metadata["modbot.recurrent_state"]["inputs"]
        self._hidden_shapes = {name: tuple(shape) for name, shape in hidden.items()}
        self.has_torque = "modbot.torque_layout" in self.metadata
        self._heightmap_shape = tuple(self.metadata["modbot.heightmap"]["shape"])
        self._heightmap_size = int(np.prod(self._heightmap_shape))
        outputs = {o.name: o.type for o in self.session.get_outputs()}
        self._output_dtype = np.float64 if outputs.get("action") == "tensor(double)" else np.float32
        self._bind()
        self.reset()

    def _bind(self) -> None:
        """Every array the graph reads or writes, allocated once and bound to it (onnxruntime's IOBinding over the
        arrays' own memory): a step copies the reading in and runs, with no per-call conversion of inputs and
        outputs. The recurrent state alternates between two sets of arrays: each step's outputs are the next
        step's inputs."""
        dtype = self._dtypes
        self._observation = np.zeros((1, len(self.observation_fields)), dtype=dtype["observation"])
        self._heightmap = np.zeros(self._heightmap_shape, dtype=dtype["heightmap"])
        self._seen = (np.zeros_like(self._observation), np.zeros_like(self._heightmap))
        self._hidden = [{name: np.zeros(shape, dtype=dtype[name]) for name, shape in self._hidden_shapes.items()}
                        for _ in range(2)]  # referenced here for as long as the bindings use them
        self._action = np.zeros((1, len(self.action_fields)), dtype=self._output_dtype)
        self._torque = np.zeros_like(self._action) if self.has_torque else None
        self._bindings = []
        for now, then in ((0, 1), (1, 0)):
            binding = self.session.io_binding()
            inputs = [("observation", self._seen[0]), ("heightmap", self._seen[1]), *self._hidden[now].items()]
            outputs = [("action", self._action), *([("torque", self._torque)] if self.has_torque else []),
                       *((f"{name}_out", value) for name, value in self._hidden[then].items())]
            for name, value in inputs:
                binding.bind_ortvalue_input(name, ort.OrtValue.ortvalue_from_numpy(value))
            for name, value in outputs:
                binding.bind_ortvalue_output(name, ort.OrtValue.ortvalue_from_numpy(value))
            self._bindings.append(binding)

    def reset(self) -> None:
        """Zero the recurrent state and forget the previous reading (at the start of each run)."""
        for hidden in self._hidden:
            for value in hidden.values():
                value[...] = 0.0
        self._has_previous = False
        self._turn = 0
        self.last_action = np.zeros(len(self.action_fields))
        self.last_torque = np.zeros(len(self.action_fields)) if self.has_torque else None

    def observation(self, state) -> np.ndarray:
        """The observed entries of a full state vector (``state_fields`` order)."""
        state = np.asarray(state, dtype=np.float64).reshape(-1)
        if state.shape[0] != len(self.state_fields):
            raise ExportedPolicyError(f"state: expected {len(self.state_fields)} values for design {self.design} "
                                f"({', '.join(self.state_fields[:3])}, ...), got {state.shape[0]}")
        return state[self._from_state]

    def step(self, state, heightmap) -> np.ndarray:
        """One control step from the full state -> joint velocity targets (rad/s, ``action_fields`` order)."""
        return self.step_observation(self.observation(state), heightmap)

    def step_observation(self, observation, heightmap) -> np.ndarray:
        """One control step from the observed entries alone -> joint velocity targets (rad/s)."""
        obs = np.asarray(observation, dtype=self._dtypes["observation"]).reshape(1, -1)
        if obs.shape[1] != len(self.observation_fields):
            raise ExportedPolicyError(f"observation: expected {len(self.observation_fields)} values for design "
                                f"{self.design} ({', '.join(self.observation_fields[:3])}, ...), got {obs.shape[1]}")
        hm = np.asarray(heightmap, dtype=self._dtypes["heightmap"])
        if hm.size != self._heightmap_size:
            raise ExportedPolicyError(f"heightmap: expected {self._heightmap_shape[1]} x {self._heightmap_shape[2]} "
                                f"heights, got shape {hm.shape}")
        hm = hm.reshape(self._heightmap_shape)
        seen_obs, seen_hm = self._seen
        if self.latency and self._has_previous:  # act on the previous reading, keep this one for the next step
            seen_obs[...], seen_hm[...] = self._observation, self._heightmap
        else:
            seen_obs[...], seen_hm[...] = obs, hm
        self._observation[...], self._heightmap[...] = obs, hm
        self._has_previous = True
        self.session.run_with_iobinding(self._bindings[self._turn])
        self._turn ^= 1
        self.last_action = self._action[0].astype(np.float64)
        if self.has_torque:
            self.last_torque = self._torque[0].astype(np.float64)
        return self.last_action * self.scale
