"""7. The Design / Run / Train panels of one browser tab (``client.gui``).

Callbacks only call ``Session`` methods, which edit pure state or enqueue simulation commands; every callback is
wrapped by ``guarded`` so bad input gives a notification naming what was wrong and never an exception in the
server. Assignments made from Python (``handle.value = ...``) also fire viser's update callbacks, with
``event.client`` None: those are ignored, so the server can mirror state into the widgets without feedback loops.
"""

from __future__ import annotations

import functools
import html
import math
import traceback

import numpy as np

from app import options
from app.page import SHORTCUTS
from modbot.design.catalog import CATALOG
from modbot.design.design import DesignError

SPEEDS = {"1x (real time)": 1.0, "2x": 2.0, "4x": 4.0, "max": math.inf}
TRAIN_DESIGNS = ("current design", "train group", "current design + train group")
TRAIN_TERRAINS = ("current terrain", "all terrains")
EXPECTED = (DesignError, ValueError, FileNotFoundError, OSError, KeyError, RuntimeError)


def guarded(session, what: str):
    """Decorator for GUI callbacks: programmatic events are ignored, errors become notifications."""

    def wrap(fn):
        @functools.wraps(fn)
        def inner(event=None):
            if event is not None and getattr(event, "client", "user") is None:
                return None  # the server assigned the value itself
            try:
                return fn(event)
            except EXPECTED as err:
                session.notify(f"{what}: not done", str(err), "error")
            except Exception as err:  # unexpected: still never crash the server
                traceback.print_exc()
                session.notify(f"{what}: internal error", f"{type(err).__name__}: {err}", "error")
            return None

        return inner

    return wrap


def graph_svg(ports, size: int = 190) -> str:
    """A top-down diagram of the design graph: the body node, one node per filled port, one edge each."""
    c, r = size / 2, size * 0.36
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}" '
             f'viewBox="0 0 {size} {size}" style="display:block;margin:auto">']
    colours = {"leg": "#28aa5a", "wheel": "#3278e6", None: "#bbbbbb"}
    for i, kind in enumerate(ports):
        port = CATALOG.body.ports[i]
        x, y = c - r * math.sin(port.angle), c - r * math.cos(port.angle)  # forward is up, left is left
        if kind is not None:
            parts.append(f'<line x1="{c}" y1="{c}" x2="{x:.1f}" y2="{y:.1f}" stroke="#555" stroke-width="2"/>')
        dash = ' stroke-dasharray="3,3"' if kind is None else ""
        label = {"leg": "L", "wheel": "W", None: "·"}[kind]
        # data-modbot-port: the page script (app.page) turns a click on the port into a port edit.
        parts.append(f'<g data-modbot-port="{i + 1}" style="cursor:pointer"><title>port {i + 1}: '
                     f'{kind or "empty"} (click to put the selected module here)</title>'
                     f'<circle cx="{x:.1f}" cy="{y:.1f}" r="17" fill="{colours[kind]}" stroke="#333"{dash}/>'
                     f'<text x="{x:.1f}" y="{y + 4:.1f}" font-size="12" text-anchor="middle" fill="white" '
                     f'font-family="sans-serif">{i + 1}{label}</text></g>')
    parts.append(f'<rect x="{c - 22}" y="{c - 26}" width="44" height="52" rx="6" fill="#8c9096" stroke="#333"/>')
    parts.append(f'<text x="{c}" y="{c + 4}" font-size="11" text-anchor="middle" fill="white" '
                 f'font-family="sans-serif">body</text>')
    parts.append(f'<text x="{c}" y="12" font-size="10" text-anchor="middle" fill="#666" '
                 f'font-family="sans-serif">front</text></svg>')
    return "".join(parts)


def torque_readout(modules, simulated, estimated) -> str:
    """The simulator's joint torques beside the policy file's torque estimate for the newest step, N·m: one line
    per module (port, type, then simulator / estimate per joint), and the RMS gap over all joints."""
    sim, est = np.asarray(simulated, dtype=float), np.asarray(estimated, dtype=float)
    lines = ["**torque** N·m, simulator / estimate"]
    k = 0
    for port, kind, joints in modules:
        pairs = " ".join(f"{sim[k + j]:+.1f}/{est[k + j]:+.1f}" for j in range(joints))
        lines.append(f"port {port} {kind}: {pairs}")
        k += joints
    gap = float(np.sqrt(np.mean((sim - est) ** 2))) if sim.size else 0.0
    lines.append(f"estimate off by {gap:.2f} N·m RMS")
    return "<br>".join(lines)


def stability_readout(design) -> str:
    """One line of the static stability check (``modbot designs --check``) for the design being simulated."""
    from modbot.design.stability import check_design

    report = check_design(design)
    mark = "✓" if report.accepted else "✗"
    return f"<small>{mark} **Stability** — {html.escape(report.summary())}</small>"


NO_USER_DESIGNS = "(none saved yet)"


def _design_labels(entries) -> tuple[list[str], list[str]]:
    shipped = [e.label for e in entries if e.shipped] or ["(none)"]
    mine = [e.label for e in entries if not e.shipped] or [NO_USER_DESIGNS]
    return shipped, mine


def graph_listing(design) -> str:
    nodes = ", ".join(f"{n.index}:{n.label}" for n in design.nodes)
    edges = ", ".join(f"{a}–{b}" for a, b in design.edges)
    return f"nodes {nodes}<br>edges {edges}"


class StudioGui:
    """Builds the panels for one session and keeps the handles the session updates."""

    def __init__(self, session, gui):
        self.session = session
        self.gui = gui
        s = session
        self._view_folder(s)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Design"):
            self._design_tab(s)
        with tabs.add_tab("Run"):
            self._run_tab(s)
        with tabs.add_tab("Train"):
            self._train_tab(s)
        self.tabs = tabs

    # --- View and help (above the tabs) ---------------------------------------------------------------------
    def _view_folder(self, s) -> None:
        gui = self.gui
        with gui.add_folder("View"):
            self.lite = gui.add_checkbox("Light render", s.lite, hint="no shadows, environment map or grid, toon "
                                         "material, half the pixels: quick under software WebGL; set by itself "
                                         "from what this browser reports")
            self.lite.on_update(guarded(s, "Light render")(lambda e: s.set_lite(self.lite.value, by_user=True)))
            self.reset_view_btn = gui.add_button("Reset view", hint="back to the default view of the robot")
            self.reset_view_btn.on_click(guarded(s, "Reset view")(lambda e: s.reset_view()))
            # The page script (app.page) types its reports here; the server writes a summary back.
            self.browser_txt = gui.add_text("Browser", "", disabled=True,
                                            hint="this page's WebGL renderer and frame rate, as it reported them")
            self.browser_txt.on_update(guarded(s, "Page")(lambda e: s.page_report(self.browser_txt.value)))
        with gui.add_folder("Help", expand_by_default=False):
            keys = " · ".join(f"**{'Space' if k == 'space' else k}** {what}" for k, what in SHORTCUTS.items())
            gui.add_markdown(
                f"**Keys** (outside text boxes): {keys}.<br>"
                "**Design**: pick Leg / Wheel / Empty, then click a port marker on the body or a port in the "
                "diagram. **Run**: Play / Pause / Reset / Step; *Protocol run* runs the paper's 200-step "
                "episode for the robot and the ghost and shows their distances. **Train**: fine-tune the "
                "shipped policy on the design in a background job; its result joins the controller lists.<br>"
                "**Links**: `?design=lwllwl&terrain=curbs&height=6` (also `seed=`) opens a design on a terrain.")

    def show_browser(self, summary: str) -> None:
        if self.browser_txt.value != summary:
            self.browser_txt.value = summary

    def show_heightmap_choice(self, on: bool) -> None:
        if self.show_hm.value != on:
            self.show_hm.value = on

    def show_lite(self, lite: bool) -> None:
        if self.lite.value != lite:
            self.lite.value = lite

    # --- Design -----------------------------------------------------------------------------------------------
    def _design_tab(self, s) -> None:
        gui = self.gui
        gui.add_markdown("Pick a module, then click a port marker (1–6) on the body to snap it on.")
        self.module = gui.add_button_group("Module", ["Leg", "Wheel", "Empty"])
        self.module.on_click(guarded(s, "Module")(lambda e: s.select_module(e.target.value)))
        self.selected = gui.add_markdown("")
        self.mirror = gui.add_checkbox("Mirror mode", False, hint="edit a port and its left-right twin together")
        self.mirror.on_update(guarded(s, "Mirror mode")(lambda e: s.set_mirror(self.mirror.value)))
        self.undo_btn = gui.add_button("Undo", icon=None)
        self.undo_btn.on_click(guarded(s, "Undo")(lambda e: s.undo()))
        self.redo_btn = gui.add_button("Redo")
        self.redo_btn.on_click(guarded(s, "Redo")(lambda e: s.redo()))
        self.design_md = gui.add_markdown("")
        self.stability_md = gui.add_markdown("")  # static stability check: margin, verdict, gait family
        self.onscreen_md = gui.add_markdown("")
        self.graph = gui.add_html("")
        with gui.add_folder("Load"):
            shipped, mine = _design_labels(options.design_entries())
            self.design_dd = gui.add_dropdown("Shipped design", shipped, initial_value=shipped[0])
            self.design_info = gui.add_markdown("")
            self.load_btn = gui.add_button("Load design")
            self.load_btn.on_click(guarded(s, "Load design")(lambda e: s.load_design(self.design_dd.value)))
            self.user_dd = gui.add_dropdown("Your designs", mine, initial_value=mine[0])
            self.user_info = gui.add_markdown("")
            self.user_load_btn = gui.add_button("Load your design", disabled=mine == [NO_USER_DESIGNS])
            self.user_load_btn.on_click(guarded(s, "Load design")(lambda e: s.load_design(self.user_dd.value)))
            for dd, md in ((self.design_dd, self.design_info), (self.user_dd, self.user_info)):
                dd.on_update(lambda e, dd=dd, md=md: self._show_entry(dd, md))
            self.set_design_entries(options.design_entries())
            self.ports_txt = gui.add_text("Port string", "", hint="six letters l/w/n for ports 1..6, e.g. lwllwl")
            self.apply_btn = gui.add_button("Apply port string")
            self.apply_btn.on_click(guarded(s, "Port string")(lambda e: s.apply_port_string(self.ports_txt.value)))
        with gui.add_folder("Save / export"):
            self.name_txt = gui.add_text("Name", "", hint="letters, digits, _ and -; saved in your own designs folder")
            self.save_btn = gui.add_button("Save design")
            self.save_btn.on_click(guarded(s, "Save design")(lambda e: s.save_design(self.name_txt.value)))
            self.download_btn = gui.add_button("Download URDF")
            self.download_btn.on_click(guarded(s, "Download URDF")(lambda e: s.download_urdf()))
        with gui.add_folder("URDF", expand_by_default=False):
            self.urdf_md = gui.add_markdown("")
            # Raw HTML <pre>: the browser inserts it directly; a 20 kB textarea or markdown code block took
            # ~0.5 s of browser time per edit under software rendering.
            self.urdf_html = gui.add_html("")

    def set_design_entries(self, entries) -> None:
        """Fill the two load lists (shipped designs, the user's own) and their descriptions."""
        self._entries = {e.label: e for e in entries}
        shipped, mine = _design_labels(entries)
        for dd, labels in ((self.design_dd, shipped), (self.user_dd, mine)):
            if tuple(dd.options) != tuple(labels):
                dd.options = labels
        self.user_load_btn.disabled = mine == [NO_USER_DESIGNS]
        self._show_entry(self.design_dd, self.design_info)
        self._show_entry(self.user_dd, self.user_info)

    def _show_entry(self, dropdown, markdown) -> None:
        entry = getattr(self, "_entries", {}).get(dropdown.value)
        text = f'<span style="font-size:12px">{entry.describe()}</span>' if entry is not None else ""
        if markdown.content != text:
            markdown.content = text

    def design_name_for(self, label: str) -> str:
        """The design name behind a load-list label (a plain name is accepted as it is)."""
        entry = getattr(self, "_entries", {}).get(label)
        return entry.name if entry is not None else str(label)

    def confirm_overwrite(self, name: str, on_yes) -> None:
        """A modal asking before a save replaces an existing design."""
        s = self.session
        with self.gui.add_modal(f"Overwrite design '{name}'?") as modal:
            self.gui.add_markdown(f"`designs/{name}.json` exists (it may be a shipped design). Replace it?")
            yes = self.gui.add_button("Overwrite", color="red")
            no = self.gui.add_button("Cancel")

            @guarded(s, "Save design")
            def _yes(event):
                modal.close()
                on_yes()

            yes.on_click(_yes)
            no.on_click(lambda e: modal.close())

    def show_design(self, editor) -> None:
        """Draft status, validation message and graph (cheap: runs on every edit)."""
        draft = editor.draft_string
        if editor.error:
            status = (f"**Draft** `{draft}` — ⚠ **invalid**: {html.escape(editor.error)}<br>"
                      f"The simulation keeps the last valid design `{editor.design.to_string()}`.")
        else:
            name = editor.design.name
            status = f"**Design** `{draft}`" + (f" ({name})" if name and name != draft else "")
        self.design_md.content = status
        self.stability_md.content = stability_readout(editor.design)
        self.graph.content = graph_svg(editor.ports) + \
            f'<div style="font-size:11px;color:#555">{graph_listing(editor.design)}</div>'
        self.undo_btn.disabled = not editor.can_undo
        self.redo_btn.disabled = not editor.can_redo

    def show_onscreen(self, running: str) -> None:
        self.onscreen_md.content = f"Robot on screen: `{running}`"

    def show_urdf(self, summary: str, text: str) -> None:
        self.urdf_text = text
        self.urdf_md.content = summary
        self.urdf_html.content = ('<pre style="max-height:320px;overflow:auto;font-size:10px;line-height:1.25;'
                                  'margin:0;padding:4px;background:#f4f4f4">' + html.escape(text) + "</pre>")

    def show_module(self, module: str, mirror: bool) -> None:
        self.selected.content = (f"Selected module: **{module}** · mirror mode: **{'on' if mirror else 'off'}**")

    # --- Run --------------------------------------------------------------------------------------------------
    def _run_tab(self, s) -> None:
        gui = self.gui
        self.readouts = gui.add_markdown("")
        self.sim_buttons = gui.add_button_group("Simulation", ["Play", "Pause", "Reset", "Step"])
        self.sim_buttons.on_click(guarded(s, "Simulation")(lambda e: s.sim_button(e.target.value)))
        self.speed = gui.add_dropdown("Speed", list(SPEEDS), initial_value="1x (real time)")
        self.speed.on_update(guarded(s, "Speed")(lambda e: s.set_speed(SPEEDS[self.speed.value])))
        self.follow = gui.add_checkbox("Camera follows robot", True)
        self.follow.on_update(guarded(s, "Camera")(lambda e: s.set_follow(self.follow.value)))
        self.show_hm = gui.add_checkbox("Show heightmap points", s.show_heightmap,
                                        hint="the 21×21 points the policy sees (off by default in the light render: "
                                             "moving them costs software WebGL a third of its frame rate)")
        # e.client is None where the server set the box itself (the render changed): not the user's choice
        self.show_hm.on_update(guarded(s, "Heightmap")(
            lambda e: s.set_heightmap_visible(self.show_hm.value, by_user=e.client is not None)))
        self.blind = gui.add_checkbox("Blindfold", False, hint="feed the controller a flat heightmap at the "
                                      "ground height under the body")
        self.blind.on_update(guarded(s, "Blindfold")(lambda e: s.set_blind(self.blind.value)))
        with gui.add_folder("Protocol run"):
            self.protocol_btn = gui.add_button("Protocol run (200 steps)", hint="the paper's episode for the robot "
                                               "and the ghost: the start of `modbot eval --seed SEED` (SEED: the "
                                               "terrain seed), 200 control steps or until the body flips")
            self.protocol_btn.on_click(guarded(s, "Protocol run")(lambda e: s.protocol_run()))
            self.protocol_md = gui.add_markdown("")
            from viser import uplot

            empty = np.zeros(1)
            self.protocol_plot = gui.add_uplot(
                (empty, empty * np.nan, empty * np.nan),
                (uplot.Series(label="time (s)"),
                 uplot.Series(label="robot (m)", stroke="#28aa5a", width=2),
                 uplot.Series(label="ghost (m)", stroke="#9a59d1", width=2, dash=[6, 4])),
                scales={"x": uplot.Scale(time=False, auto=True)},
                axes=(uplot.Axis(label="time (s)"), uplot.Axis(label="forward (m)")),
                title="Distance over time", aspect=1.8, visible=False)
        with gui.add_folder("Terrain"):
            names = options.terrain_names() or ["flat"]
            name, height, seed = s.terrain_args
            lo, hi, step = options.HEIGHT_RANGE_CM
            self.terrain = gui.add_dropdown("Type", names, initial_value=name if name in names else names[0])
            self.height = gui.add_slider("Feature height (cm)", lo, hi, step, float(min(max(height, lo), hi)))
            self.seed = gui.add_number("Seed", int(seed), min=0, max=2**31 - 1, step=1)
            for h in (self.terrain, self.height, self.seed):
                h.on_update(guarded(s, "Terrain")(lambda e: s.set_terrain(
                    self.terrain.value, self.height.value, self.seed.value)))
        with gui.add_folder("Controller"):
            opts = s.controller_options()
            self.controller = gui.add_dropdown("Controller", list(opts),
                                               initial_value=options.label_for_spec(s.controller_spec, opts))
            self.controller.on_update(guarded(s, "Controller")(lambda e: s.set_controller(self.controller.value)))
            self.refresh_btn = gui.add_button("Refresh controller list")
            self.refresh_btn.on_click(guarded(s, "Refresh")(lambda e: s.refresh_controllers()))
        with gui.add_folder("Compare side by side"):
            self.compare = gui.add_checkbox("Show comparison ghost", False,
                                            hint="a second robot with its own simulator and controller, from the "
                                            "same start on the same ground, drawn translucent")
            self.ghost_ctl = gui.add_dropdown("Ghost controller", list(opts), initial_value=options.TRIPOD)
            for h in (self.compare, self.ghost_ctl):
                h.on_update(guarded(s, "Compare")(lambda e: s.set_compare(self.compare.value, self.ghost_ctl.value)))
            self.ghost_blind = gui.add_checkbox("Blindfold ghost", False, hint="the ghost's own blindfold: run "
                                                "the same controller sighted and blind side by side")
            self.ghost_blind.on_update(guarded(s, "Blindfold ghost")(lambda e: s.set_ghost_blind(
                self.ghost_blind.value)))

    def show_terrain(self, name: str, height_cm: float, seed: int) -> None:
        """Put the terrain widgets back to what runs (after a refused value)."""
        for handle, value in ((self.terrain, name), (self.height, float(height_cm)), (self.seed, int(seed))):
            if handle.value != value:
                handle.value = value

    def set_controller_options(self, opts: dict[str, str], main_spec: str, ghost_spec: str) -> None:
        labels = list(opts)
        for handle, spec in ((self.controller, main_spec), (self.ghost_ctl, ghost_spec)):
            if tuple(labels) != tuple(handle.options):
                handle.options = labels
            label = options.label_for_spec(spec, opts)
            if label in labels and handle.value != label:
                handle.value = label

    def show_readouts(self, r: dict) -> None:
        flipped = "**yes**" if r["flipped"] else "no"
        speed = "max" if math.isinf(r["speed_factor"]) else f"{r['speed_factor']:g}×"
        name, height, seed = r["terrain"]
        text = (f"**t** {r['time']:.1f} s · **forward** {r['distance']:.2f} m · **speed** {r['speed']:.2f} m/s<br>"
                f"**heading** {r['heading_deg']:+.0f}° · **flipped** {flipped} · "
                f"{'**playing**' if r['playing'] else 'paused'} ({speed})<br>"
                f"**terrain** {name} {height:g} cm, seed {seed}<br>"
                f"**controller** `{options.controller_label(r['controller'])}`"
                + (" · **blindfolded**" if r["blind"] else ""))
        if "ghost_distance" in r:
            text += (f"<br>**ghost** `{options.controller_label(r['ghost_controller'])}`, "
                     + ("**blindfolded**" if r.get("ghost_blind") else "sighted")
                     + f": forward {r['ghost_distance']:.2f} m" + (" (flipped)" if r["ghost_flipped"] else ""))
        if r.get("torque_estimate") is not None:
            text += "<br>" + torque_readout(r["torque_modules"], r["torque_sim"], r["torque_estimate"])
        if self.readouts.content != text:
            self.readouts.content = text

    def show_protocol(self, p) -> None:
        """The protocol run's live distance plot and, once it has ended, its summary (``app.sim_worker.Protocol``)."""
        tracks = p.tracks
        n = max((len(t.times) for t in tracks.values()), default=1)
        longest = max(tracks.values(), key=lambda t: len(t.times))
        x = np.asarray(longest.times, dtype=float)

        def series(slot):
            out = np.full(n, np.nan)
            if slot in tracks:
                out[:len(tracks[slot].distances)] = tracks[slot].distances
            return out

        self.protocol_plot.data = (x, series("main"), series("ghost"))
        self.protocol_plot.visible = True
        head = (f"**Protocol run** on {p.terrain} {p.height_cm:g} cm, seed {p.seed} (start seed {p.start_seed}), "
                f"{p.design}")
        if p.cancelled:
            state = f"stopped: {p.cancelled}"
        elif p.finished:
            state = "done"
        else:
            state = f"step {max(t.steps for t in tracks.values())} of {p.steps}"
        lines = [f"{head} — {state}"]
        for slot, t in tracks.items():
            who = "robot" if slot == "main" else "ghost"
            ctl = options.controller_label(t.controller)
            end = (f"**{t.distance:.2f} m**, heading error {math.degrees(t.heading_error):.0f}°, "
                   f"flipped {'**yes**' if t.flipped else 'no'}" if t.done else f"{t.distance:.2f} m so far")
            lines.append(f"{who} `{ctl}`{' (blindfolded)' if t.blind else ''}: {end}")
        if p.finished and not p.cancelled:
            main = tracks["main"]
            lines.append(f"Same figures as `modbot eval --controller {options.controller_label(main.controller)} "
                         f"--design {p.design} --terrain {p.terrain} --height-cm {p.height_cm:g} --seed {p.seed} "
                         "--episodes 1`" + (" (without the blindfold)" if main.blind else ""))
        self.protocol_md.content = "<br>".join(lines)

    # --- Train ------------------------------------------------------------------------------------------------
    def _train_tab(self, s) -> None:
        gui = self.gui
        gui.add_markdown("Train in a background process (`modbot train`): one job at a time; it keeps running "
                         "when the page is reloaded, and its policy joins the controller lists when it ends.")
        with gui.add_folder("Fine-tune this design"):
            self.finetune_md = gui.add_markdown("")
            preset = options.finetune_preset()
            self.finetune_iters = gui.add_number("Iterations", int(preset.get("iterations", 3)), min=1, max=1000,
                                                 step=1, hint="MBRL iterations: model → policy → fresh data")
            self.finetune_iters.on_update(lambda e: self.show_finetune(s.editor.design, s.terrain_args))
            self.finetune_btn = gui.add_button("Fine-tune the shipped policy on this design", color="green")
            self.finetune_btn.on_click(guarded(s, "Fine-tune")(lambda e: s.start_finetune(
                int(self.finetune_iters.value))))
            self.compare_btn = gui.add_button("Compare the result with the shipped policy", disabled=True,
                                              hint="Run tab: the fine-tuned policy drives the robot, the shipped "
                                              "one the ghost; then Protocol run")
            self.compare_btn.on_click(guarded(s, "Compare")(lambda e: s.compare_with_shipped()))
        with gui.add_folder("Other training", expand_by_default=False):
            presets = options.train_presets()
            self.train_preset = gui.add_dropdown("Preset", presets, initial_value="smoke" if "smoke" in presets
                                                 else presets[0], hint="modbot/train/presets: smoke is seconds-scale")
            self.train_designs = gui.add_dropdown("Designs", list(TRAIN_DESIGNS), initial_value=TRAIN_DESIGNS[0])
            self.train_terrains = gui.add_dropdown("Terrains", list(TRAIN_TERRAINS), initial_value=TRAIN_TERRAINS[0])
            self.train_iters = gui.add_number("Iterations", 2, min=1, max=10000, step=1)
            self.finetune = gui.add_checkbox("Start from the Run tab's checkpoint", True,
                                             hint="fine-tune the Run tab's controller if it is a checkpoint")
            self.train_start = gui.add_button("Start training")
            self.train_start.on_click(guarded(s, "Start training")(lambda e: s.start_training(
                self.train_designs.value, self.train_terrains.value, int(self.train_iters.value),
                self.finetune.value, self.train_preset.value)))
        self.train_cancel = gui.add_button("Cancel training", color="red", disabled=True)
        self.train_cancel.on_click(guarded(s, "Cancel training")(lambda e: s.cancel_training()))
        self.train_progress = gui.add_progress_bar(0.0)
        self.train_md = gui.add_markdown("No training job yet.")
        from viser import uplot

        empty = np.zeros(1)
        self.train_plot = gui.add_uplot(
            (empty, empty * np.nan, empty * np.nan),
            (uplot.Series(label="iteration"),
             uplot.Series(label="eval distance (m)", stroke="#3278e6", width=2),
             uplot.Series(label="imagined reward / imitation loss", stroke="#e0702a", width=2)),
            scales={"x": uplot.Scale(time=False, auto=True)},
            # Whole iterations only on the x axis (uPlot would otherwise tick 0.5, 1.5, ...).
            axes=(uplot.Axis(label="iteration", incrs=(1, 2, 5, 10, 20, 50, 100, 200, 500, 1000)), uplot.Axis()),
            title="Training curve", aspect=1.6, visible=False)
        with gui.add_folder("Job folders", expand_by_default=False):
            self.runs_md = gui.add_markdown("")
            self.runs_dd = gui.add_dropdown("Job", ["(none)"], initial_value="(none)")
            self.runs_delete = gui.add_button("Delete job folder", color="red")
            self.runs_delete.on_click(guarded(s, "Delete job")(lambda e: s.delete_job(self.runs_dd.value)))
        self.show_job_runs(s.job_runs())
        self._plot_key = None

    def show_job_runs(self, runs: list[dict]) -> None:
        """The job folders under the studio's runs folder, with what each costs on disk."""
        total = sum(r["bytes"] for r in runs)
        lines = [f"- `{r['name']}`: {r['state']}, {r['bytes'] / 1e6:.1f} MB" for r in runs[:20]]
        self.runs_md.content = (f"{len(runs)} job folder(s), {total / 1e6:.1f} MB in all" +
                                ("\n" + "\n".join(lines) if lines else ""))
        names = [r["name"] for r in runs if r["state"] != "running"] or ["(none)"]
        self.runs_dd.options = names
        self.runs_delete.disabled = names == ["(none)"]


    def show_finetune(self, design, terrain_args) -> None:
        """What the fine-tune button would run: the design and terrain from the editor, the preset's budget."""
        preset = options.finetune_preset()
        iters = int(self.finetune_iters.value)
        head = (f"Starts from `{options.controller_label(str(preset.get('init_checkpoint', '')))}` and trains on "
                f"**{design.name or design.to_string()}** (`{design.to_string()}`) on **{terrain_args[0]}**")
        budget = f"Budget: {iters} iteration{'s' if iters != 1 else ''}; "
        imitation = preset.get("imitation", {})
        if imitation.get("enabled"):
            # The preset states what is shown here: reading the trainer's config defaults would import torch.
            gaits = imitation.get("gaits")
            heights = ", ".join(f"{h:g}" for h in imitation.get("heights_cm", [])) or "?"
            search = imitation.get("search_height_cm")
            search = f"{search:g}" if isinstance(search, (int, float)) else "?"
            text = (f"{head}: it imitates the baseline gait tuned to the design (first a search over "
                    f"{len(gaits) if gaits else 'its'} gaits at {search} cm)."
                    f"<br>{budget}each: {imitation.get('episodes', '?')} demonstration episodes per height "
                    f"({heights} cm), "
                    f"{imitation.get('clone', {}).get('steps', '?')} cloning steps (preset `finetune`).")
        else:
            data = preset.get("data", {})
            start = ("from the checkpoint's curriculum level" if preset.get("init_curriculum") else "from flat ground")
            text = (f"{head} (its curriculum climbs {start} in 2 cm levels).<br>{budget}each: "
                    f"{preset.get('model_steps_first', '?')} model steps (first), {preset.get('policy_steps', '?')} "
                    f"policy steps, {data.get('initial_episodes', '?')} random + {data.get('policy_episodes', '?')} "
                    f"policy + {data.get('noisy_episodes', '?')} noisy episodes per level (preset `finetune`).")
        if self.finetune_md.content != text:
            self.finetune_md.content = text

    def show_job(self, status) -> None:
        """Progress bar, status line and the reward / distance curve of the job (``app.jobs.JobStatus``)."""
        if status is None:
            self.train_md.content = "No training job yet."
            self.train_progress.value = 0.0
            self.train_cancel.disabled = True
            return
        self.compare_btn.disabled = status.state != "done"
        self.train_progress.value = float(np.clip(100 * status.fraction, 0, 100))
        self.train_progress.animated = status.state == "running"
        self.train_md.content = status.describe()
        self.train_cancel.disabled = status.state != "running"
        history = status.history
        key = (status.run_dir, len(history))
        if key == self._plot_key or not history:
            return
        self._plot_key = key
        it = np.array([h.get("iteration", i) for i, h in enumerate(history)], dtype=float)
        dist = np.array([_num(h.get("eval_distance")) for h in history], dtype=float)
        # the second curve: an MBRL run's imagined reward, an imitating run's cloning loss
        rew = np.array([_num(h.get("imitation_loss", h.get("imagined_reward"))) for h in history], dtype=float)
        self.train_plot.data = (it, dist, rew)
        self.train_plot.visible = True


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")
