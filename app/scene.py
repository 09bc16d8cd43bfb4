"""4. Drawing into one client's scene (``client.scene``): robot, ghost, terrain, port markers, heightmap points.

Robot: one scene frame per URDF link, named by the link (``/robot/port3_leg_upper``), each with that link's
visuals (``build_urdf(design).robot.links[*].visuals``: box / cylinder / sphere primitives made into
``trimesh.creation`` meshes, merged per colour) as children at their visual origins. Every tick the frames get
the link world poses PyBullet reports (``Simulator.link_poses()``), all inside one ``atomic()`` block so the
browser applies a whole pose set at once. No forward kinematics runs in Python.

Nothing here is thread-safe by itself: the session's simulation thread is the only caller for the robot,
ghost, terrain and heightmap nodes (see ``app.session``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from modbot.design.catalog import CATALOG
from modbot.design.design import Design
from modbot.design.urdf import build_urdf

PORT_MARKER_HEIGHT = 0.16  # marker centre above the plate top, m: above the leg's shoulder actuator
PORT_MARKER_OUTSET = 0.09  # markers sit this far outside their port, radially, m: apart, and off the modules
PORT_MARKER_RADIUS = 0.05
MODULE_NAMES = {"leg": "leg", "wheel": "wheel", None: "empty"}
MODULE_COLOURS = {"leg": (40, 170, 90), "wheel": (50, 120, 230), None: (170, 170, 170)}
GROUND_COLOUR = (196, 186, 170)
FEATURE_COLOUR = (150, 130, 110)


def _colour(visual) -> tuple[int, int, int]:
    rgba = None
    if visual.material is not None and visual.material.color is not None:
        rgba = visual.material.color.rgba
    if rgba is None:
        return (160, 160, 160)
    return tuple(int(round(255 * float(c))) for c in rgba[:3])


def visual_mesh(visual) -> trimesh.Trimesh | None:
    """A URDF visual (primitive geometry) as a mesh in its link's frame."""
    g = visual.geometry
    if g.box is not None:
        mesh = trimesh.creation.box(extents=np.asarray(g.box.size, dtype=float))
    elif g.cylinder is not None:
        mesh = trimesh.creation.cylinder(radius=float(g.cylinder.radius), height=float(g.cylinder.length),
                                         sections=20)
    elif g.sphere is not None:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=float(g.sphere.radius))
    else:
        return None  # meshes are not produced by modbot's URDFs
    if visual.origin is not None:
        mesh.apply_transform(np.asarray(visual.origin, dtype=float))
    return mesh


@dataclass
class LinkMeshes:
    """One link's visuals merged per colour: [(colour, vertices, faces)]."""

    name: str
    parts: list[tuple[tuple[int, int, int], np.ndarray, np.ndarray]] = field(default_factory=list)


def _link_entry(link) -> LinkMeshes:
    by_colour: dict[tuple[int, int, int], list[trimesh.Trimesh]] = {}
    for visual in link.visuals:
        mesh = visual_mesh(visual)
        if mesh is not None:
            by_colour.setdefault(_colour(visual), []).append(mesh)
    entry = LinkMeshes(link.name)
    for colour, meshes in by_colour.items():
        merged = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
        entry.parts.append((colour, np.asarray(merged.vertices, np.float32), np.asarray(merged.faces, np.int32)))
    return entry


_LINK_CACHE: dict[str, LinkMeshes] = {}


def link_meshes(design: Design) -> dict[str, LinkMeshes]:
    """Link name → merged visual meshes, from the design's URDF.

    A link's visuals depend only on its name (body, or module type + port: ``port3_leg_upper``), so they are
    cached by name: the first call builds the all-legs and all-wheels URDFs, later designs only look up."""
    if not _LINK_CACHE:
        for letters in ("llllll", "wwwwww"):
            for link in build_urdf(Design.from_string(letters)).robot.links:
                _LINK_CACHE[link.name] = _link_entry(link)
    out = {"body": _LINK_CACHE["body"]}
    for node in design.modules:
        prefix = f"port{node.port}_{node.type}_"
        out.update({n: m for n, m in _LINK_CACHE.items() if n.startswith(prefix)})
    return out


def _fast_pose_writer():
    """A pose writer that queues viser's position/orientation messages directly.

    The public setters (``frame.position = ...``) validate, cast and compare each vector: ~0.12 ms per link
    against ~0.012 ms for the message itself (measured: 4.5 vs 0.47 ms for 19 links). The poses come straight
    from PyBullet and are finite, so the fast path skips that; it uses viser internals and falls back to the
    setters if they are not there (another viser version)."""
    try:
        from viser import _messages

        set_pos, set_rot = _messages.SetPositionMessage, _messages.SetOrientationMessage
    except (ImportError, AttributeError):
        return None

    def write(handle, position, wxyz) -> bool:
        impl = getattr(handle, "_impl", None)
        queue = getattr(getattr(impl, "api", None), "_queue_scene_message", None)
        if queue is None or getattr(impl, "removed", False):
            return False
        impl.position[:] = position
        impl.wxyz[:] = wxyz
        queue(set_pos(impl.name, position))
        queue(set_rot(impl.name, wxyz))
        return True

    return write


_WRITE_POSE = _fast_pose_writer()


def set_pose(handle, position, wxyz) -> None:
    """Set a scene node's pose (position 3-tuple, wxyz 4-tuple of floats)."""
    if _WRITE_POSE is None or not _WRITE_POSE(handle, tuple(position), tuple(wxyz)):
        handle.position = position
        handle.wxyz = wxyz


def mesh_material(lite: bool) -> str:
    """The meshes' material in the light or the full render. Under software WebGL three.js's toon material costs
    far less per pixel than its physically based standard one: with it the studio's bench played at 11.5 instead
    of 6.5 frames per second and showed a rebuilt robot 340 instead of 500 ms after a click (docs/studio.md)."""
    return "toon3" if lite else "standard"


class RobotView:
    """Frames per link under ``root``, posed in world coordinates straight from PyBullet."""

    def __init__(self, scene, root: str = "/robot", opacity: float | None = None,
                 tint: tuple[int, int, int] | None = None, material: str = "standard"):
        self.scene = scene
        self.root = root
        self.opacity = opacity
        self.tint = tint
        self.material = material
        self.frames: list = []
        self.link_names: list[str] = []
        self.design: Design | None = None
        self._root_handle = None
        self._drawn: dict[str, object] = {}  # every link frame made so far, shown or hidden
        self._meshes: list = []  # every mesh handle made, for a change of material

    def set_material(self, material: str) -> None:
        """Redraw every mesh made so far (and later ones) with ``material``."""
        self.material = material
        for mesh in self._meshes:
            mesh.material = material

    def build(self, design: Design, link_names: list[str], positions=None, wxyz=None) -> None:
        """Show the frames and meshes for ``design``; ``link_names`` in ``link_poses()`` order.

        A link's visuals depend only on its name, so a link frame once made is kept (hidden when its port holds
        something else) and shown again later: after ``prebuild`` a port edit sends no mesh at all, only
        visibility flags and poses, which keeps the click-to-screen time short."""
        meshes = link_meshes(design)
        missing = [n for n in link_names if n not in meshes]
        if missing:
            raise ValueError(f"robot view: PyBullet links {missing} are not in the URDF of {design}")
        self._ensure_root()
        wanted = set(link_names)
        for name in self.link_names:
            if name not in wanted and name in self._drawn:
                self._drawn[name].visible = False
        frames = []
        for i, name in enumerate(link_names):
            pose = None if positions is None else (tuple(positions[i]), tuple(wxyz[i]))
            frame = self._drawn.get(name)
            if frame is None:
                frame = self._make(name, meshes[name], visible=True, pose=pose)
            else:
                if pose is not None:
                    set_pose(frame, *pose)
                if name not in self.link_names:
                    frame.visible = True
            frames.append(frame)
        self.frames = frames
        self.link_names = list(link_names)
        self.design = design

    def prebuild(self) -> None:
        """Make (hidden) every link any design can have, so later port edits only toggle visibility."""
        if self._root_handle is None:
            return
        link_meshes(Design.from_string("llllll"))  # fills the cache of every link's visuals
        for name, meshes in _LINK_CACHE.items():
            if name not in self._drawn:
                self._make(name, meshes, visible=False)

    def _ensure_root(self) -> None:
        if self._root_handle is None:
            self._root_handle = self.scene.add_frame(self.root, show_axes=False)

    def _make(self, name: str, meshes: LinkMeshes, visible: bool, pose=None):
        extra = {} if pose is None else {"position": pose[0], "wxyz": pose[1]}
        frame = self.scene.add_frame(f"{self.root}/{name}", show_axes=False, visible=visible, **extra)
        for k, (colour, vertices, faces) in enumerate(meshes.parts):
            colour = self.tint if self.tint is not None else colour
            self._meshes.append(self.scene.add_mesh_simple(
                f"{self.root}/{name}/visual{k}", vertices, faces, color=colour, opacity=self.opacity,
                flat_shading=False, cast_shadow=self.opacity is None, material=self.material))
        self._drawn[name] = frame
        return frame

    def update(self, positions: np.ndarray, wxyz: np.ndarray) -> None:
        """Set every link frame's world pose (call inside ``atomic()``)."""
        for frame, p, q in zip(self.frames, np.asarray(positions, dtype=float).tolist(),
                               np.asarray(wxyz, dtype=float).tolist()):
            set_pose(frame, p, q)

    def set_visible(self, visible: bool) -> None:
        if self._root_handle is not None:
            self._root_handle.visible = visible

    def clear(self) -> None:
        if self._root_handle is not None:
            self._root_handle.remove()
        self._root_handle = None
        self.frames = []
        self.link_names = []
        self.design = None
        self._drawn = {}
        self._meshes = []


def port_local_position(port: int) -> np.ndarray:
    """Where port ``port``'s marker sits in the body frame."""
    p = CATALOG.body.ports[port - 1]
    radial = np.array([p.x, p.y]) / max(float(np.hypot(p.x, p.y)), 1e-9)
    x, y = np.array([p.x, p.y]) + PORT_MARKER_OUTSET * radial
    return np.array([x, y, CATALOG.body.half_thickness + PORT_MARKER_HEIGHT])


class PortMarkers:
    """Six clickable spheres, each labelled with its number and what it holds ("2 wheel"), in a frame that
    follows the body pose; they sit outside and above their ports so that neither they nor their labels
    overlap, and no module hides one."""

    def __init__(self, scene, on_click, root: str = "/ports"):
        self.scene = scene
        self.frame = scene.add_frame(root, show_axes=False)
        self.root = root
        self.on_click = on_click
        self.handles: dict[int, object] = {}
        self.labels: dict[int, object] = {}
        self.kinds: dict[int, str | None] = {}
        for port in range(1, 7):
            self._add(port, None)
            p = port_local_position(port)
            self.labels[port] = scene.add_label(f"{root}/label{port}", f"{port} {MODULE_NAMES[None]}",
                                                position=tuple(p + [0, 0, PORT_MARKER_RADIUS + 0.01]),
                                                anchor="bottom-center", font_screen_scale=1.15)

    def _add(self, port: int, kind: str | None) -> None:
        handle = self.scene.add_icosphere(f"{self.root}/port{port}", radius=PORT_MARKER_RADIUS,
                                          color=MODULE_COLOURS[kind], subdivisions=2,
                                          position=tuple(port_local_position(port)), cast_shadow=False)
        handle.on_click(lambda event, port=port: self.on_click(port, event))
        self.handles[port] = handle
        self.kinds[port] = kind

    def set_kinds(self, ports) -> None:
        """Colour each marker by the module its port holds in the draft (green leg, blue wheel, grey empty)."""
        for port, kind in enumerate(ports, start=1):
            if self.kinds.get(port, "unset") != kind:
                self.handles[port].color = MODULE_COLOURS[kind]
                self.labels[port].text = f"{port} {MODULE_NAMES[kind]}"
                self.kinds[port] = kind

    def follow(self, position, wxyz) -> None:
        set_pose(self.frame, np.asarray(position, dtype=float).tolist(), np.asarray(wxyz, dtype=float).tolist())

    def set_visible(self, visible: bool) -> None:
        self.frame.visible = visible

    def world_position(self, port: int) -> np.ndarray:
        """The marker's world position (for aiming clicks)."""
        from app.projection import quat_to_matrix

        return quat_to_matrix(self.frame.wxyz) @ port_local_position(port) + np.asarray(self.frame.position)


GROUND_MARGIN = (10.0, 40.0, 25.0)  # drawn ground beyond the features: behind, ahead, to each side, m


def ground_extent(terrain) -> tuple[float, float, float, float]:
    """The drawn ground: the features' extent plus ``GROUND_MARGIN``. PyBullet's ground plane is unbounded, so
    a robot that walks past the last feature (or turns off to the side) is still drawn on ground: no robot gets
    this far in a run at any speed the catalogue's modules reach (40 m ahead is > 2 m/s for 16.7 s)."""
    x_min, x_max, y_min, y_max = terrain.extent
    back, ahead, side = GROUND_MARGIN
    return x_min - back, x_max + ahead, y_min - side, y_max + side


def draw_terrain(scene, terrain, name: str = "/terrain", grid: bool = True, material: str = "standard") -> None:
    """The terrain as meshes: the ground quad and the feature boxes in a darker colour, and the ground grid
    (``grid``; see :func:`draw_grid`)."""
    from modbot.terrain import terrain_mesh

    vertices, faces = terrain_mesh(terrain)
    gx0, gx1, gy0, gy1 = ground_extent(terrain)
    ground = np.array([[gx0, gy0, 0.0], [gx1, gy0, 0.0], [gx1, gy1, 0.0], [gx0, gy1, 0.0]], np.float32)
    scene.add_mesh_simple(f"{name}/ground", ground, faces[:2], color=GROUND_COLOUR, flat_shading=True,
                          side="double", cast_shadow=False, material=material)
    if len(faces) > 2:
        scene.add_mesh_simple(f"{name}/features", vertices[4:], faces[2:] - 4, color=FEATURE_COLOUR,
                              flat_shading=True, material=material)
    else:
        scene.remove_by_name(f"{name}/features")
    draw_grid(scene, terrain, name, grid)


def draw_grid(scene, terrain, name: str = "/terrain", visible: bool = True) -> None:
    """The 0.5 m ground grid over the drawn ground, or none. The light render goes without it: viser draws it as a
    shader over the whole ground, and under software WebGL that costs about a fifth of every frame
    (docs/studio.md)."""
    if not visible:
        scene.remove_by_name(f"{name}/grid")
        return
    x_min, x_max, y_min, y_max = ground_extent(terrain)
    scene.add_grid(f"{name}/grid", width=x_max - x_min, height=y_max - y_min, cell_size=0.5,
                   section_size=1.0, position=((x_min + x_max) / 2, (y_min + y_max) / 2, 0.001),
                   cell_color=(170, 160, 145), section_color=(130, 120, 105))


HEIGHT_BAND_M = 0.05  # the points' colour steps every 5 cm of terrain height
TOP_HEIGHT_M = 0.4  # blue at the ground, red from 40 cm up


def heightmap_colours(heights: np.ndarray, blind: bool) -> np.ndarray:
    """One RGB row per point: grey when blindfolded, else blue → red by terrain height in 5 cm bands. The bands
    keep the colours unchanged over most steps, so they need not be sent again: a point cloud whose colours
    change redraws at about two thirds of the frame rate of one whose points alone move (docs/studio.md)."""
    if blind:
        return np.tile(np.array([[120, 120, 120]], np.uint8), (len(heights), 1))
    banded = np.round(np.asarray(heights, dtype=float) / HEIGHT_BAND_M) * HEIGHT_BAND_M
    rel = np.clip(banded / TOP_HEIGHT_M, 0, 1)
    return np.column_stack([40 + 215 * rel, 120 + 60 * (1 - rel), 255 * (1 - rel)]).astype(np.uint8)


class HeightmapView:
    """The 21×21 points the policy sees, drawn in the world (terrain height under each point)."""

    def __init__(self, scene, name: str = "/heightmap"):
        from modbot.terrain import heightmap_offsets

        self.scene = scene
        self.name = name
        self.offsets = heightmap_offsets().reshape(-1, 2)
        self.handle = None
        self.visible = True
        self._colours: np.ndarray | None = None  # the colours last sent

    def update(self, state: np.ndarray, heightmap: np.ndarray, blind: bool) -> None:
        if not self.visible:
            return
        x, y, z, yaw = state[0], state[1], state[2], state[5]
        c, s = np.cos(yaw), np.sin(yaw)
        ox, oy = self.offsets[:, 0], self.offsets[:, 1]
        points = np.column_stack([x + c * ox - s * oy, y + s * ox + c * oy,
                                  z + np.asarray(heightmap, dtype=float).reshape(-1) + 0.012]).astype(np.float32)
        colours = heightmap_colours(points[:, 2], blind)
        if self.handle is None:
            self.handle = self.scene.add_point_cloud(self.name, points, colours, point_size=0.011,
                                                     point_shape="circle", precision="float32")
        else:
            self.handle.points = points
            if not np.array_equal(colours, self._colours):
                self.handle.colors = colours
        self._colours = colours

    def set_visible(self, visible: bool) -> None:
        self.visible = visible
        if self.handle is not None:
            self.handle.visible = visible
