"""The bad-input table: one row per bad input, run through ``warp_paper.app.cli.main`` in-process.

Each row gives the command line (with the files it needs), the exit code, and a piece of the one
line the command must print. Every row checks: that exit code; exactly one line on stderr, no
traceback; and, for bad input (exit 2), that nothing was written: the whole test directory is
byte for byte as before, so no --out was created, and each row that writes an --out runs twice,
once into a new --out and once with --overwrite into an existing output directory of warp-paper's
(holding a foreign file), which must be left as it was. A few rows run as real processes
(``python -m warp_paper``) for the exit code and stderr a shell sees.

Placeholders in the arguments: {tmp} the test's directory, {home} its stand-in for the home
directory, {ck} a checkpoint a row's setup wrote, {good} a valid checkpoint.
"""

import json
import os
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import pytest
from helpers import PAPER_PULL_APART_FLAGS

from warp_paper.app.cli import main
from warp_paper.app.outdir import MARKER, claim


@dataclass
class Case:
    args: list
    words: str
    code: int = 2
    setup: Optional[Callable] = None  # setup(tmp, good) writes what the row needs; may return a held object
    out: bool = True  # append --out {tmp}/out (and run the existing-output variant)


def row(name, args, words, code=2, setup=None, out=True):
    return name, Case(list(args), words, code, setup, out)


def run(*args):
    """``warp-paper run`` of the default scenario (each row fails before its first step)."""
    return ["run", "--quiet", *args]


def small(*args):
    """``warp-paper run`` of two steps on a 6 x 6 grid."""
    return ["run", "--grid", "6", "--steps", "2", "--quiet", *args]


def sets(*overrides):
    return run(*[a for o in overrides for a in ("--set", o)])


def toml(text, name="c.toml"):
    def setup(tmp, good):
        (tmp / name).write_text(text)
    return setup


def data(content: bytes, name="c.toml"):
    def setup(tmp, good):
        (tmp / name).write_bytes(content)
    return setup


def config_row(name, text, words):
    """A row running ``--config {tmp}/c.toml`` holding ``text`` plus a fixed bottom edge."""
    return row(name, ["run", "--config", "{tmp}/c.toml", "--steps", "2", "--quiet"], words,
               setup=toml(text + '\n[boundary]\nfixed = [{ edge = "bottom" }]\n'))


def mesh_file(points, cells, name="sheet.vtu", cell_type="triangle"):
    """A row meshing from a file written with meshio."""
    def setup(tmp, good):
        import meshio

        meshio.write(tmp / name, meshio.Mesh(np.column_stack([points, np.zeros(len(points))]), [(cell_type, cells)]))
        toml(f'[mesh]\nkind = "file"\nfile = "{tmp / name}"\n[boundary]\nfixed = [{{ edge = "bottom" }}]\n')(tmp, good)
    return setup


def raw_mesh(content: bytes, name):
    def setup(tmp, good):
        (tmp / name).write_bytes(content)
        toml(f'[mesh]\nkind = "file"\nfile = "{tmp / name}"\n[boundary]\nfixed = [{{ edge = "bottom" }}]\n')(tmp, good)
    return setup


def checkpoint(change):
    """A setup writing {tmp}/ck.npz: the valid checkpoint with ``change(arrays, meta)`` applied."""
    def setup(tmp, good):
        with np.load(good) as f:
            arrays = {k: f[k] for k in f.files}
        meta = json.loads(str(arrays.pop("meta")))
        change(arrays, meta)
        if "meta" not in arrays:
            arrays["meta"] = np.array(json.dumps(meta))
        np.savez(tmp / "ck.npz", **arrays)
    return setup


def array(name, value):
    return checkpoint(lambda a, m: a.__setitem__(name, value(a[name]) if callable(value) else value))


def meta(key, value):
    return checkpoint(lambda a, m: m.__setitem__(key, value))


def meta_drop(key):
    return checkpoint(lambda a, m: m.pop(key))


def at(index, value):
    """An array with one entry replaced."""
    def change(a):
        a = a.copy()
        a[index] = value
        return a
    return change


def without_meta(tmp, good):
    with np.load(good) as f:
        np.savez(tmp / "ck.npz", **{k: f[k] for k in f.files if k != "meta"})


def npy(tmp, good):
    """An .npy file (one array, not an archive) named like a checkpoint."""
    with open(tmp / "ck.npz", "wb") as f:
        np.save(f, np.zeros(3))


def ck_bytes(make):
    def setup(tmp, good):
        (tmp / "ck.npz").write_bytes(make(good.read_bytes()))
    return setup


def zip_of(names):
    def setup(tmp, good):
        with zipfile.ZipFile(tmp / "ck.npz", "w") as z:
            for n in names:
                z.writestr(n, "hello")
    return setup


def directory(kind):
    """A setup making {tmp}/d: 'foreign' (someone's files), 'marked' (a run's output), 'file'."""
    def setup(tmp, good):
        d = tmp / "d"
        if kind == "file":
            d.write_text("a file")
            return None
        d.mkdir()
        (d / "thesis.txt").write_text("four years")
        if kind == "marked":
            (d / MARKER).write_text(json.dumps({"command": "run"}))
        if kind == "busy":
            (d / "thesis.txt").unlink()
            return claim(d, "run", ["run", "--scenario", "hole"])
        return None
    return setup


def symlink(tmp, good):
    directory("marked")(tmp, good)
    (tmp / "link").symlink_to(tmp / "d")


RESUME = ["resume", "{tmp}/ck.npz", "--quiet"]
MESH_FILE = ["run", "--config", "{tmp}/c.toml", "--steps", "2", "--quiet"]
GOOD_TRIANGLES = np.array([[0, 1, 2], [1, 3, 2]])
SQUARE_POINTS = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.0], [0.5, -1.0]], dtype=float)

ROWS = [
    # -- options and the command line -------------------------------------------------------
    row("no-command", [], "required: command", out=False),
    row("unknown-command", ["frobnicate"], "invalid choice", out=False),
    row("unknown-option", run("--gird", "10"), "unrecognized arguments"),
    row("grid-not-int", run("--grid", "abc"), "argument --grid"),
    row("steps-not-int", run("--steps", "many"), "argument --steps"),
    row("seed-not-int", run("--seed", "x"), "argument --seed"),
    row("max-nodes-not-int", run("--max-nodes", "lots"), "argument --max-nodes"),
    row("save-every-not-int", run("--save-every", "x"), "argument --save-every"),
    row("model-unknown", run("--model", "beam"), "argument --model"),
    row("mode-unknown", run("--mode", "plastic"), "argument --mode"),
    row("dtype-unknown", run("--dtype", "float16"), "argument --dtype"),
    row("solver-unknown", run("--solver", "mumps"), "argument --solver"),
    row("until-unknown", run("--until", "never"), "argument --until"),
    row("grid-1", run("--grid", "1"), "at least 2"),
    row("grid-0", run("--grid", "0"), "at least 2"),
    row("grid-negative", run("--grid", "-5"), "at least 2"),
    row("grid-100000", run("--grid", "100000"), "about 1e+10 nodes"),
    row("grid-5000", run("--grid", "5000"), "run.max_nodes = 4000000"),
    row("grid-1e308", sets("mesh.grid=1e308"), "gives about inf nodes"),
    row("grid-beyond-a-float", sets("mesh.grid=1" + "0" * 400), "must be a finite number"),
    row("max-nodes-below-the-mesh", run("--grid", "24", "--max-nodes", "100"), "the limit is run.max_nodes = 100"),
    row("max-nodes-0", run("--max-nodes", "0"), "run.max_nodes must be positive"),
    row("max-nodes-negative", run("--max-nodes", "-3"), "run.max_nodes"),
    row("steps-negative", run("--steps", "-1"), "run.steps must be >= 0"),
    row("device-unknown", run("--device", "tpu"), "run.device"),
    row("save-every-0", run("--save-every", "0"), "--save-every must be >= 1"),
    row("checkpoint-every-negative", run("--checkpoint-every", "-1"), "--checkpoint-every must be >= 0"),
    row("export-unknown", run("--export", "gif"), "unknown format 'gif'"),
    row("export-one-unknown", run("--export", "obj,xyz"), "unknown format 'xyz'"),
    row("save-states-without-out", run("--save-states"), "need --out", out=False),
    row("checkpoints-without-out", run("--checkpoint-every", "2"), "need --out", out=False),
    row("export-without-out", run("--export", "vtu"), "need --out", out=False),
    row("scenario-unknown", run("--scenario", "nope"), "unknown scenario 'nope'"),
    row("scenario-misspelt", run("--scenario", "paper-fig1"), "did you mean 'paper-fig1b'"),
    row("scenario-custom-without-config", run("--scenario", "custom"), "--scenario custom needs --config"),
    row("scenario-and-config", run("--scenario", "hole", "--config", "{tmp}/c.toml"), "either --scenario or --config",
        setup=toml("")),
    row("config-missing", run("--config", "{tmp}/missing.toml"), "no such file"),
    row("config-a-directory", run("--config", "{tmp}"), "is a directory"),
    row("config-not-utf8", run("--config", "{tmp}/c.toml"), "not UTF-8", setup=data(b"[mesh]\nkind = \"gr\xe9d\"\n")),
    row("config-binary", run("--config", "{tmp}/c.toml"), "not UTF-8", setup=data(bytes(range(256)))),
    row("config-not-toml", run("--config", "{tmp}/c.toml"), "not valid TOML", setup=data(b"[mesh\nkind = 3")),
    row("config-empty", run("--config", "{tmp}/c.toml"), "boundary.fixed is empty", setup=data(b"")),
    row("set-without-equals", run("--set", "material.tau"), "expected section.key=value"),
    row("set-without-section", run("--set", "tau=2"), "expected section.key=value"),
    row("set-unknown-section", run("--set", "foo.bar=1"), "unknown config section [foo]"),
    row("set-misspelt-key", run("--set", "material.tua=2"), "unknown key material.tua (did you mean 'tau'?)"),
    row("set-misspelt-run-key", run("--set", "run.mdoe=\"paper\""), "unknown key run.mdoe"),
    row("set-misspelt-mesh-key", run("--set", "mesh.edge_lenght=0.01"), "unknown key mesh.edge_lenght"),
    config_row("config-unknown-section", "foo = 1\n", "unknown config section [foo]"),
    config_row("config-section-not-a-table", "mesh = 5\n", "[mesh] must be a table"),
    # -- material ----------------------------------------------------------------------------
    *[row(f"material-{key}-{label}", sets(f"material.{key}={value}"), f"material.{key}")
      for key, values in {"E": ["-1", "0", '"abc"', "true", "nan", "inf", "[1.0]", "{a = 1}"],
                          "A": ["0", "-1", '"x"', "-inf"], "t": ["0", '"x"', "nan"],
                          "nu": ["0.5", "-1", '"x"', "true", "0.7"], "tau": ["-2", "0", '"x"', "inf"],
                          "strength": ["0", "-5e7", '"x"', "true", "nan"], "toughness": ["0", "-1", '"x"', "inf"]}.items()
      for label, value in zip(["a", "b", "c", "d", "e", "f", "g", "h"], values)],
    row("material-E-beyond-a-float", sets("material.E=1" + "0" * 400), "material.E must be a finite number"),
    row("material-tau-beyond-a-float", sets("material.tau=-1" + "0" * 400), "material.tau must be a finite number"),
    # -- run ---------------------------------------------------------------------------------
    *[row(f"run-{key}-{label}", sets(f"run.{key}={value}"), f"run.{key}")
      for key, values in {"mode": ['"plastic"', "3"], "element": ['"beam"'], "steps": ["-1", "2.5", '"x"'],
                          "seed": ["1.5", '"x"'], "events_per_step": ["0", "1.5", "true", '"x"'],
                          "criterion": ['"x"'], "h_ref": ["0", "-1", '"x"'], "dt": ["0", "-1", '"abc"', "nan"],
                          "detached": ['"keep"'], "until": ['"never"'], "dtype": ['"float16"', "32"],
                          "solver": ['"mumps"'], "device": ["3", '"tpu"'], "deterministic": ['"yes"', "1"],
                          "max_nodes": ["0", "-1", "2.5", '"x"'], "propagation": ['"always"', "1"],
                          "equilibrium_cap": ["0", "-1", "2.5", "true"]}.items()
      for label, value in zip(["a", "b", "c", "d"], values)],
    row("propagation-equilibrium-in-paper-mode", sets('run.propagation="equilibrium"'),
        "run.propagation = 'equilibrium' needs run.mode = 'elastic'"),
    row("material-criterion-in-paper-mode", sets('run.criterion="material"'),
        "run.criterion = 'material' needs run.mode = 'elastic' and run.element = 'cst'"),
    row("material-criterion-truss", sets('run.criterion="material"', 'run.mode="elastic"'),
        "run.criterion = 'material' needs run.mode = 'elastic' and run.element = 'cst'"),
    row("material-criterion-without-strength", sets('run.criterion="material"', 'run.mode="elastic"',
                                                    'run.element="cst"'), "needs material.strength and material.toughness"),
    row("material-criterion-without-toughness", sets('run.criterion="material"', 'run.mode="elastic"',
                                                     'run.element="cst"', "material.strength=5e7"),
        "needs material.toughness"),
    # -- solver ------------------------------------------------------------------------------
    row("solver-key-misspelt", sets("solver.amg_sweep=2"), "unknown key solver.amg_sweep (did you mean 'amg_sweeps'?)"),
    row("solver-amg-sweeps-0", sets("solver.amg_sweeps=0"), "solver.amg_sweeps must be an integer >= 1"),
    row("solver-amg-sweeps-fractional", sets("solver.amg_sweeps=1.5"), "solver.amg_sweeps"),
    row("solver-amg-theta-1", sets("solver.amg_theta=1.0"), "solver.amg_theta must be a number in [0, 1)"),
    row("solver-amg-precision", sets('solver.amg_precision="half"'), "solver.amg_precision must be one of"),
    row("solver-cholmod-rtol-0", sets("solver.cholmod_rtol=0"), "solver.cholmod_rtol must be positive"),
    row("solver-cholmod-refactor-negative", sets("solver.cholmod_refactor_below=-1"), "solver.cholmod_refactor_below"),
    row("solver-cg-iterations-text", sets('solver.cg_max_iterations="many"'), "solver.cg_max_iterations"),
    row("solver-sksparse-update-cut-1", sets("solver.sksparse_update_cut=1.0"),
        "solver.sksparse_update_cut must be a number in [0, 1)"),
    # -- loads -------------------------------------------------------------------------------
    *[row(f"load-rate-{label}", sets(f"load.rate={value}"), "load.rate")
      for label, value in [("0", "0"), ("negative", "-1"), ("text", '"x"'), ("nan", "nan")]],
    row("loads-not-a-list", sets("load.loads=5"), "load.loads must be a list"),
    row("loads-entry-not-a-table", sets('load.loads=["top"]'), "load.loads[0] must be a table"),
    row("load-two-kinds", sets('load.loads=[{edge="top", force=[1.0, 0.0], displacement=[0.0, 0.1]}]'),
        "exactly one of force, total_force, traction, displacement"),
    row("load-no-vector", sets('load.loads=[{edge="top"}]'), "exactly one of"),
    row("load-force-3-numbers", sets('load.loads=[{edge="top", force=[1.0, 0.0, 0.0]}]'),
        "load.loads[0].force must be 2"),
    row("load-force-text", sets('load.loads=[{edge="top", force=["a", "b"]}]'), "load.loads[0].force"),
    row("load-force-bool", sets('load.loads=[{edge="top", force=[true, 0.0]}]'), "load.loads[0].force"),
    row("load-force-nan", sets('load.loads=[{edge="top", force=[nan, 0.0]}]'), "load.loads[0].force"),
    row("load-force-inf", sets('load.loads=[{edge="top", force=[inf, 0.0]}]'), "load.loads[0].force"),
    row("load-total-force-nan", sets('load.loads=[{edge="top", total_force=[0.0, nan]}]'),
        "load.loads[0].total_force"),
    row("load-displacement-inf", sets('load.loads=[{edge="top", displacement=[0.0, -inf]}]'),
        "load.loads[0].displacement"),
    row("load-selects-nothing", sets('load.loads=[{box=[5.0, 5.0, 6.0, 6.0], force=[1.0, 0.0]}]'),
        "load.loads[0] = "),
    row("load-unknown-region-key", sets('load.loads=[{edge="top", radius=1.0, force=[1.0, 0.0]}]'),
        "unknown key 'radius'"),
    row("load-edge-unknown", sets('load.loads=[{edge="middle", force=[1.0, 0.0]}]'), "load.loads[0].edge must be"),
    row("load-edge-number", sets('load.loads=[{edge=5, force=[1.0, 0.0]}]'), "load.loads[0].edge must be"),
    row("load-box-3-numbers", sets('load.loads=[{box=[0.0, 0.0, 1.0], force=[1.0, 0.0]}]'),
        "load.loads[0].box must be 4"),
    row("load-box-text", sets('load.loads=[{box="all", force=[1.0, 0.0]}]'), "load.loads[0].box"),
    row("load-circle-2-numbers", sets('load.loads=[{circle=[0.1, 0.1], force=[1.0, 0.0]}]'),
        "load.loads[0].circle must be 3"),
    row("load-circle-negative-radius", sets('load.loads=[{circle=[0.1, 0.1, -1.0], force=[1.0, 0.0]}]'),
        "radius must be positive"),
    row("load-nodes-out-of-range", sets('load.loads=[{nodes=[99999], force=[1.0, 0.0]}]'),
        "load.loads[0].nodes must be node indices"),
    row("load-nodes-negative", sets('load.loads=[{nodes=[-1], force=[1.0, 0.0]}]'), "load.loads[0].nodes"),
    row("load-nodes-fractional", sets('load.loads=[{nodes=[0.5], force=[1.0, 0.0]}]'), "load.loads[0].nodes"),
    row("load-nodes-text", sets('load.loads=[{nodes=["a"], force=[1.0, 0.0]}]'), "load.loads[0].nodes"),
    row("load-nodes-empty", sets('load.loads=[{nodes=[], force=[1.0, 0.0]}]'), "load.loads[0].nodes"),
    row("load-nodes-nested", sets('load.loads=[{nodes=[[0, 1]], force=[1.0, 0.0]}]'), "load.loads[0].nodes"),
    row("load-second-entry", sets('load.loads=[{edge="top", force=[1.0, 0.0]}, {edge="top", force=[1.0]}]'),
        "load.loads[1].force"),
    # -- boundary ----------------------------------------------------------------------------
    row("fixed-empty", sets("boundary.fixed=[]"), "boundary.fixed is empty"),
    row("fixed-not-a-list", sets("boundary.fixed=5"), "boundary.fixed must be a list"),
    row("fixed-a-table", sets('boundary.fixed={edge="bottom"}'), "boundary.fixed must be a list"),
    row("fixed-entry-text", sets('boundary.fixed=["bottom"]'), "boundary.fixed[0] must be a table"),
    row("fixed-with-force", sets('boundary.fixed=[{edge="bottom", force=[1.0, 0.0]}]'), "fixed regions take no force"),
    row("fixed-selects-nothing", sets("boundary.fixed=[{box=[5.0, 5.0, 6.0, 6.0]}]"), "selects no node"),
    row("fixed-one-node", sets("boundary.fixed=[{nodes=[0]}]"), "at least two are needed"),
    row("fixed-unknown-key", sets('boundary.fixed=[{edge="bottom", width=1.0}]'), "unknown key 'width'"),
    row("fixed-edge-unknown", sets('boundary.fixed=[{edge="middle"}]'), "boundary.fixed[0].edge must be"),
    row("fixed-no-selector", sets("boundary.fixed=[{}]"), "selects nothing"),
    row("fixed-dofs-unknown", sets('boundary.fixed=[{edge="bottom", dofs="z"}]'),
        'boundary.fixed[0].dofs must be "x", "y" or "xy"'),
    row("fixed-dofs-number", sets('boundary.fixed=[{edge="bottom", dofs=1}]'), "boundary.fixed[0].dofs must be"),
    row("fixed-dofs-list", sets('boundary.fixed=[{edge="bottom", dofs=["x"]}]'), "boundary.fixed[0].dofs must be"),
    row("fixed-rollers-slide", sets('boundary.fixed=[{edge="bottom", dofs="y"}]'),
        "rollers that stop its rigid motion"),
    row("load-dofs-on-a-force", sets('load.loads=[{edge="top", force=[1.0, 0.0], dofs="x"}]'),
        "load.loads[0].dofs applies to a prescribed displacement only"),
    row("load-dofs-unknown", sets('load.loads=[{edge="top", displacement=[0.0, 1e-4], dofs="xz"}]'),
        "load.loads[0].dofs must be"),
    row("load-traction-3-numbers", sets('load.loads=[{edge="top", traction=[1.0, 0.0, 0.0]}]'),
        "load.loads[0].traction must be 2"),
    row("load-traction-nan", sets('load.loads=[{edge="top", traction=[nan, 0.0]}]'), "load.loads[0].traction"),
    row("load-traction-inside", sets('load.loads=[{box=[0.05, 0.05, 0.1, 0.1], traction=[1.0, 0.0]}]'),
        "covers no part of the boundary"),
    row("load-traction-unknown-key", sets('load.loads=[{edge="top", traction=[1.0, 0.0], width=2}]'),
        "unknown key 'width'"),
    # -- meshes: kinds and keys --------------------------------------------------------------
    row("kind-unknown", sets('mesh.kind="triangle"'), "mesh.kind must be one of"),
    row("kind-number", sets("mesh.kind=5"), "mesh.kind must be one of"),
    row("grid-fractional", sets("mesh.grid=24.5"), "24.5"),
    row("grid-text", sets('mesh.grid="x"'), "'x'"),
    row("nx-1", sets("mesh.nx=1"), "at least 2"),
    row("nx-fractional", sets("mesh.nx=5.5"), "mesh.nx must be an integer"),
    row("width-negative", sets("mesh.width=-1.0"), "mesh.width must be positive"),
    row("width-0", sets("mesh.width=0"), "mesh.width must be positive"),
    row("width-text", sets('mesh.width="wide"'), "mesh.width"),
    row("width-nan", sets("mesh.width=nan"), "mesh.width"),
    row("width-1e200", sets("mesh.width=1e200"), "mesh.width 1e+200 m is beyond"),
    row("height-0", sets("mesh.height=0"), "mesh.height must be positive"),
    row("grid-with-edge-length", sets("mesh.edge_length=0.01"), "mesh.edge_length does not apply to a mesh of kind 'grid'"),
    row("grid-with-outline", sets("mesh.outline=[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]"), "mesh.outline does not apply"),
    row("grid-with-holes", sets("mesh.holes=[[0.1, 0.1, 0.02]]"), "mesh.holes does not apply to a mesh of kind 'grid'"),
    row("grid-with-slits", sets("mesh.slits=[[[0.0, 0.1], [0.05, 0.1]]]"), "mesh.slits does not apply"),
    row("grid-with-file", sets('mesh.file="sheet.vtu"'), "mesh.file does not apply to a mesh of kind 'grid'"),
    # -- meshes: equilateral -----------------------------------------------------------------
    *[row(f"equilateral-{name}", ["run", "--scenario", "edge-notch", "--steps", "2", "--quiet", "--set", value], words)
      for name, value, words in [
          ("edge-length-0", "mesh.edge_length=0", "mesh.edge_length must be positive"),
          ("edge-length-negative", "mesh.edge_length=-0.01", "mesh.edge_length must be positive"),
          ("edge-length-text", 'mesh.edge_length="fine"', "mesh.edge_length"),
          ("edge-length-1e-5", "mesh.edge_length=1e-5", "gives about"),
          ("with-holes", "mesh.holes=[[0.1, 0.1, 0.02]]", "mesh.holes does not apply to a mesh of kind 'equilateral'"),
          ("with-outline", "mesh.outline=[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]", "mesh.outline does not apply"),
          ("with-file", 'mesh.file="a.vtu"', "mesh.file does not apply"),
          ("with-grid", "mesh.grid=30", "mesh.grid (--grid) applies to grid meshes"),
          ("slit-outside", "mesh.slits=[[[0.3, 0.1], [0.4, 0.1]]]", "mesh.slits[0] [[0.3, 0.1], [0.4, 0.1]] is not inside"),
          ("slit-off-lattice", "mesh.slits=[[[0.02, 0.05], [0.1, 0.07]]]", "does not follow a line of the equilateral"),
          ("slit-text", 'mesh.slits=[["a", "b"]]', "mesh.slits[0] must be a list of points"),
          ("slit-3-points", "mesh.slits=[[[0.0, 0.1], [0.04, 0.1], [0.08, 0.1]]]", "mesh.slits[0] must be two"),
          ("slit-zero-length", "mesh.slits=[[[0.04, 0.1], [0.04, 0.1]]]", "mesh.slits[0] has zero length"),
          ("width-1e200", "mesh.width=1e200", "mesh.width 1e+200 m is beyond"),
          ("edge-length-1e308", "mesh.edge_length=1e308", "mesh.edge_length 1e+308 m is longer than the sheet"),
          ("edge-length-1e-300", "mesh.edge_length=1e-300", "gives about"),
          ("slits-not-a-list", "mesh.slits=5", "mesh.slits must be a list"),
          ("slits-a-bool", "mesh.slits=true", "mesh.slits must be a list"),
      ]],
    config_row("equilateral-without-edge-length", '[mesh]\nkind = "equilateral"\n', "mesh.edge_length is required"),
    row("grid-on-equilateral-flag", ["run", "--scenario", "edge-notch", "--grid", "30", "--steps", "2", "--quiet"],
        "mesh.grid (--grid) applies to grid meshes"),
    # -- meshes: polygons, holes, slits ------------------------------------------------------
    *[row(f"polygon-{name}", ["run", "--scenario", "hole", "--steps", "2", "--quiet", "--set", value], words)
      for name, value, words in [
          ("with-width", "mesh.width=1.0", "mesh.width does not apply to a mesh of kind 'polygon'"),
          ("with-nx", "mesh.nx=10", "mesh.nx (--grid) applies to grid meshes"),
          ("outline-text", 'mesh.outline=[["a", 0.0], [1.0, 0.0], [1.0, 1.0]]', "mesh.outline must be a list of points"),
          ("outline-bool", "mesh.outline=[[true, 0.0], [1.0, 0.0], [1.0, 1.0]]", "mesh.outline must be a list of points"),
          ("outline-ragged", "mesh.outline=[[0.0, 0.0], [1.0], [1.0, 1.0]]", "mesh.outline"),
          ("outline-2-points", "mesh.outline=[[0.0, 0.0], [1.0, 0.0]]", "at least 3 points"),
          ("outline-crossing", "mesh.outline=[[0.0, 0.0], [0.2, 0.2], [0.2, 0.0], [0.0, 0.2]]",
           "mesh.outline intersects itself"),
          ("outline-nan", "mesh.outline=[[0.0, 0.0], [nan, 0.0], [0.2, 0.2]]", "mesh.outline has a non-finite"),
          ("outline-1e200", "mesh.outline=[[0.0, 0.0], [1e200, 0.0], [1e200, 1e200], [0.0, 1e200]]",
           "mesh.outline has a coordinate of 1e+200 m"),
          ("outline-collinear", "mesh.outline=[[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]]", "mesh.outline encloses no area"),
          ("outline-not-a-list", "mesh.outline=5", "mesh.outline"),
          ("edge-length-0", "mesh.edge_length=0", "mesh.edge_length must be positive"),
          ("edge-length-1e-5", "mesh.edge_length=1e-5", "mesh.edge_length = 1e-05 on an outline"),
          ("edge-length-1e-300", "mesh.edge_length=1e-300", "gives about inf nodes"),
          ("edge-length-1e308", "mesh.edge_length=1e308", "mesh.edge_length 1e+308 m is longer than the sheet"),
          ("outline-beyond-a-float", "mesh.outline=[[0, 0], [1" + "0" * 400 + ", 0], [1, 1]]", "mesh.outline has a coordinate beyond"),
          ("hole-outside", "mesh.holes=[[0.5, 0.5, 0.05]]", "mesh.holes[0] (circle at (0.5, 0.5), radius 0.05) is not inside"),
          ("hole-larger-than-the-sheet", "mesh.holes=[[0.1, 0.1, 0.5]]", "mesh.holes[0] (circle"),
          ("hole-crossing-the-outline", "mesh.holes=[[0.19, 0.1, 0.03]]", "is not inside the outline"),
          ("holes-overlapping", "mesh.holes=[[0.08, 0.1, 0.03], [0.12, 0.1, 0.03]]", "mesh.holes[1] overlaps holes[0]"),
          ("holes-nested", "mesh.holes=[[0.1, 0.1, 0.06], [0.1, 0.1, 0.02]]", "mesh.holes[1] overlaps holes[0]"),
          ("hole-radius-0", "mesh.holes=[[0.1, 0.1, 0.0]]", "radius must be positive"),
          ("hole-radius-negative", "mesh.holes=[[0.1, 0.1, -0.03]]", "radius must be positive"),
          ("hole-text", 'mesh.holes=[["a", "b", "c"]]', "mesh.holes[0] must be 3"),
          ("hole-2-numbers", "mesh.holes=[[0.1, 0.1]]", "mesh.holes[0] must be a list of at least 3 points"),
          ("hole-polygon-outside", "mesh.holes=[[[0.3, 0.3], [0.4, 0.3], [0.4, 0.4]]]", "mesh.holes[0] is not inside"),
          ("hole-polygon-text", 'mesh.holes=[[["a", 0.1], [0.12, 0.1], [0.12, 0.12]]]', "mesh.holes[0] must be a list"),
          ("holes-not-a-list", "mesh.holes=5", "mesh.holes must be a list"),
          ("slit-outside", "mesh.slits=[[[0.3, 0.1], [0.4, 0.1]]]", "mesh.slits[0] [[0.3, 0.1], [0.4, 0.1]] is not inside"),
          ("slit-leaving-the-sheet", "mesh.slits=[[[0.1, 0.02], [0.3, 0.02]]]", "is not inside the outline"),
          ("slit-into-the-hole", "mesh.slits=[[[0.02, 0.1], [0.1, 0.1]]]", "mesh.slits[0] [[0.02, 0.1], [0.1, 0.1]] runs into holes[0]"),
          ("slit-zero-length", "mesh.slits=[[[0.02, 0.02], [0.02, 0.02]]]", "zero length"),
          ("slit-text", 'mesh.slits=[[["a", 0.0], [0.1, 0.1]]]', "mesh.slits[0] must be a list of points"),
          ("slits-not-a-list", "mesh.slits=5", "mesh.slits must be a list"),
      ]],
    config_row("polygon-without-outline", '[mesh]\nkind = "polygon"\nedge_length = 0.02\n', "mesh.outline"),
    config_row("polygon-without-edge-length", ('[mesh]\nkind = "polygon"\noutline = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]\n'),
        "mesh.edge_length is required"),
    # -- meshes: files -----------------------------------------------------------------------
    config_row("file-missing", '[mesh]\nkind = "file"\nfile = "/nonexistent/sheet.vtu"\n', "mesh.file: no such file"),
    config_row("file-key-missing", '[mesh]\nkind = "file"\n', "mesh.file: no such file"),
    config_row("file-with-grid", '[mesh]\nkind = "file"\nfile = "a.vtu"\ngrid = 8\n', "mesh.grid (--grid) applies"),
    row("file-garbage-vtu", MESH_FILE, "mesh.file", setup=raw_mesh(b"garbage\x00\x01 not a mesh", "g.vtu")),
    row("file-garbage-ply", MESH_FILE, "cannot read it as a mesh", setup=raw_mesh(b"ply\ngarbage", "g.ply")),
    row("file-empty-vtu", MESH_FILE, "cannot read it as a mesh", setup=raw_mesh(b"", "e.vtu")),
    row("file-text-obj", MESH_FILE, "mesh.file", setup=raw_mesh(b"this is not an obj file\n", "t.obj")),
    row("file-unknown-extension", MESH_FILE, "cannot read it as a mesh", setup=raw_mesh(b"1 2 3", "sheet.xyz")),
    row("file-no-triangles", MESH_FILE, "has no triangle cells",
        setup=mesh_file(SQUARE_POINTS[:4], np.array([[0, 1], [1, 3]]), cell_type="line")),
    row("file-repeated-node", MESH_FILE, "repeats a node",
        setup=mesh_file(SQUARE_POINTS, np.array([[0, 1, 2], [1, 3, 2], [0, 1, 1]]))),
    row("file-degenerate", MESH_FILE, "degenerate",
        setup=mesh_file(SQUARE_POINTS, np.array([[0, 1, 2], [1, 3, 2], [0, 1, 4]]))),
    row("file-non-manifold", MESH_FILE, "non-manifold",
        setup=mesh_file(SQUARE_POINTS, np.array([[0, 1, 2], [1, 3, 2], [0, 1, 3]]))),
    row("file-unused-node", MESH_FILE, "belongs to no triangle",
        setup=mesh_file(SQUARE_POINTS, np.array([[0, 1, 2], [1, 3, 2], [0, 5, 1]]))),
    row("file-coordinates-1e200", MESH_FILE, "beyond the +-1e+06 m",
        setup=mesh_file(SQUARE_POINTS[:4] * 1e200, GOOD_TRIANGLES)),
    row("file-coordinates-nan", MESH_FILE, "non-finite position",
        setup=mesh_file(np.array([[0, 0], [1, 0], [0, np.nan], [1, 1]], float), GOOD_TRIANGLES)),
    row("file-too-large", MESH_FILE + ["--max-nodes", "3"], "the limit is run.max_nodes = 3",
        setup=mesh_file(SQUARE_POINTS[:4], GOOD_TRIANGLES)),
    # -- checkpoints -------------------------------------------------------------------------
    row("checkpoint-missing", ["resume", "{tmp}/none.npz", "--quiet"], "no such file"),
    row("checkpoint-empty", RESUME, "the file is empty", setup=data(b"", "ck.npz")),
    row("checkpoint-text", RESUME, "not an .npz archive", setup=data(b"step = 5\nnodes = 3\n", "ck.npz")),
    row("checkpoint-random", RESUME, "not an .npz archive", setup=data(bytes(np.random.default_rng(3).integers(0, 256, 4096, dtype=np.uint8)), "ck.npz")),
    row("checkpoint-npy", RESUME, "not an .npz archive", setup=npy),
    row("checkpoint-truncated", RESUME, "corrupt or truncated", setup=ck_bytes(lambda b: b[: len(b) // 2])),
    row("checkpoint-corrupt", RESUME, "corrupt or truncated",
        setup=ck_bytes(lambda b: b[:200] + bytes(x ^ 0x5A for x in b[200:-200]) + b[-200:])),
    row("checkpoint-zip-of-text", RESUME, "not a warp-paper checkpoint (missing", setup=zip_of(["notes.txt"])),
    row("checkpoint-missing-arrays", RESUME, "missing node_displacement",
        setup=checkpoint(lambda a, m: a.pop("node_displacement"))),
    row("checkpoint-missing-meta", RESUME, "missing meta", setup=without_meta),
    row("checkpoint-object-array", RESUME, "holds an object array",
        setup=array("node_load", np.array([{"a": 1}], dtype=object))),
    row("checkpoint-positions-3d", RESUME, "node_position has shape",
        setup=array("node_position", lambda a: np.zeros((len(a), 3)))),
    row("checkpoint-rest-1d", RESUME, "node_rest_position has shape", setup=array("node_rest_position", lambda a: a[:, 0])),
    row("checkpoint-rest-scalar", RESUME, "node_rest_position has shape", setup=array("node_rest_position", np.array(1.0))),
    row("checkpoint-fewer-displacements", RESUME, "node_displacement has shape",
        setup=array("node_displacement", lambda a: a[:-1])),
    row("checkpoint-float-triangles", RESUME, "tri_nodes has dtype float64",
        setup=array("tri_nodes", lambda a: a.astype(float))),
    row("checkpoint-triangle-out-of-range", RESUME, "tri_nodes holds indices outside", setup=array("tri_nodes", at((0, 0), 10 ** 6))),
    row("checkpoint-triangle-negative", RESUME, "tri_nodes holds indices outside", setup=array("tri_nodes", at((1, 2), -1))),
    row("checkpoint-no-triangles", RESUME, "tri_nodes holds no triangle", setup=array("tri_nodes", lambda a: a[:0])),
    row("checkpoint-triangles-clockwise", RESUME, "rest mesh is invalid",
        setup=array("tri_nodes", lambda a: a[:, [0, 2, 1]].copy())),
    row("checkpoint-fixed-int", RESUME, "node_fixed has dtype", setup=array("node_fixed", lambda a: a.astype(np.int8))),
    row("checkpoint-rest-nan", RESUME, "node_rest_position holds a non-finite", setup=array("node_rest_position", at((2, 0), np.nan))),
    row("checkpoint-position-nan", RESUME, "node_position holds a non-finite", setup=array("node_position", at((5, 1), np.nan))),
    row("checkpoint-displacement-inf", RESUME, "node_displacement holds a non-finite", setup=array("node_displacement", at((0, 0), np.inf))),
    row("checkpoint-load-nan", RESUME, "node_load holds a non-finite", setup=array("node_load", at((0, 1), np.nan))),
    row("checkpoint-prescribed-inf", RESUME, "node_fixed_displacement holds a non-finite",
        setup=array("node_fixed_displacement", at((0, 1), -np.inf))),
    row("checkpoint-crack-edge-out-of-range", RESUME, "crack_edge_nodes holds indices outside",
        setup=array("crack_edge_nodes", at((0, 1), 10 ** 6))),
    row("checkpoint-partner-out-of-range", RESUME, "crack_edge_partner holds indices outside",
        setup=array("crack_edge_partner", at(0, 10 ** 6))),
    row("checkpoint-partner-unpaired", RESUME, "crack_edge_partner does not pair",
        setup=array("crack_edge_partner", lambda a: np.roll(a, 1))),
    row("checkpoint-crack-id-negative", RESUME, "crack_edge_crack holds a negative", setup=array("crack_edge_crack", at(0, -1))),
    row("checkpoint-arc-nan", RESUME, "crack_edge_arc holds a non-finite", setup=array("crack_edge_arc", at((0, 0), np.nan))),
    row("checkpoint-load-rate-0", RESUME, "load_rate must be positive", setup=array("load_rate", np.array(0.0))),
    row("checkpoint-load-rate-nan", RESUME, "load_rate holds a non-finite", setup=array("load_rate", np.array(np.nan))),
    row("checkpoint-load-rate-shape", RESUME, "load_rate has shape", setup=array("load_rate", np.ones(2))),
    row("checkpoint-meta-not-json", RESUME, "meta is not valid JSON", setup=array("meta", np.array("{not json"))),
    row("checkpoint-meta-a-list", RESUME, "meta must be a JSON object", setup=array("meta", np.array("[1, 2]"))),
    row("checkpoint-meta-numbers", RESUME, "meta must be one JSON string", setup=array("meta", np.arange(3))),
    row("checkpoint-meta-missing-key", RESUME, "missing state_step", setup=meta_drop("state_step")),
    *[row(f"checkpoint-meta-{key}-{label}", RESUME, f"meta.{key}", setup=meta(key, value))
      for key, label, value in [
          ("state_time", "nan", float("nan")), ("state_time", "negative", -1.0), ("state_time", "text", "x"),
          ("state_step", "negative", -1), ("state_step", "fractional", 2.5), ("state_step", "text", "x"),
          ("state_step", "bool", True), ("topology_version", "negative", -1), ("wall_seconds", "inf", float("inf")),
          ("steps", "text", "x"), ("steps", "numbers", [5]), ("steps", "bad-step", [{"step": "x", "timings": {}}]),
          ("events", "text", "x"), ("sim_events", "text", "x"),
          ("sim_events", "node-negative", [[0, {"node": -1, "normal": [1.0, 0.0], "eigenvalue": 1.0}]]),
          ("sim_events", "node-out-of-range", [[0, {"node": 10 ** 6, "normal": [1.0, 0.0], "eigenvalue": 1.0}]]),
          ("sim_events", "normal-nan", [[0, {"node": 0, "normal": [float("nan"), 0.0], "eigenvalue": 1.0}]]),
          ("sim_events", "not-pairs", [[0]]),
          ("detached", "text", "x"), ("detached", "bad-entry", [{"first_node": "a"}]),
          ("options", "text", "x"), ("options", "save-every-0", {"save_every": 0}),
          ("options", "checkpoint-every-negative", {"checkpoint_every": -1}), ("options", "export-text", {"export": "vtu"}),
          ("options", "unknown-key", {"bogus": 1}), ("options", "save-states-text", {"save_states": "yes"}),
          ("stopped", "text", "yes"), ("scenario", "number", 5), ("config", "text", "x"),
      ]],
    row("checkpoint-config-invalid", RESUME, "the checkpoint's config is invalid: material.E",
        setup=checkpoint(lambda a, m: m["config"]["material"].__setitem__("E", -1.0))),
    row("checkpoint-config-unknown-key", RESUME, "the checkpoint's config is invalid: unknown key run.bogus",
        setup=checkpoint(lambda a, m: m["config"]["run"].__setitem__("bogus", 1))),
    row("checkpoint-options-export-unknown", RESUME, "unknown format 'gif'", setup=meta("options", {"export": ["gif"]})),
    row("resume-without-out", ["resume", "{good}", "--quiet"], "resume needs --out", out=False),
    row("resume-overwrite-its-own-run", ["resume", "{good}", "--out", "{goodrun}", "--overwrite", "--quiet"],
        "which this command reads", out=False),
    # -- output directories ------------------------------------------------------------------
    *[row(f"out-{name}{'-overwrite' if ow else ''}", run("--out", where, *(["--overwrite"] if ow else [])), words, out=False)
      for name, where, words in [("dot", ".", "current directory"), ("parent", "..", "current directory"),
                                 ("home", "{home}", "home directory"), ("root", "/", "root directory")]
      for ow in (False, True)],
    row("out-a-file", run("--out", "{tmp}/d"), "exists and is not a directory", setup=directory("file"), out=False),
    row("out-under-a-file", run("--out", "{tmp}/d/run"), "a file", setup=directory("file"), out=False),
    row("out-cannot-be-created", run("--out", "/proc/warp-paper-test/run"), "cannot create", out=False),
    row("out-symlink-overwrite", run("--out", "{tmp}/link", "--overwrite"), "symbolic link", setup=symlink, out=False),
    row("out-foreign", run("--out", "{tmp}/d"), "not a warp-paper output directory", setup=directory("foreign"), out=False),
    row("out-foreign-overwrite", run("--out", "{tmp}/d", "--overwrite"), "not a warp-paper output directory",
        setup=directory("foreign"), out=False),
    row("out-marked-without-overwrite", run("--out", "{tmp}/d"), "pass --overwrite", setup=directory("marked"), out=False),
    row("out-in-use", run("--out", "{tmp}/d", "--overwrite"), "is in use by pid", setup=directory("busy"), out=False),
    row("figure-out-foreign", ["figure", "noise", "--out", "{tmp}/d", "--overwrite"], "not a warp-paper output",
        setup=directory("foreign"), out=False),
    row("figure-out-dot", ["figure", "noise", "--out", "."], "current directory", out=False),
    row("figure-unknown", ["figure", "nope"], "invalid choice"),
    row("figure-without-out", ["figure", "noise"], "required: --out", out=False),
    row("demo-out-foreign", ["demo", "--frames", "2", "--out", "{tmp}/d"], "not a warp-paper output directory",
        setup=directory("foreign"), out=False),
    row("demo-out-a-runs-output", ["demo", "--frames", "2", "--out", "{tmp}/d"], "demo replaces only a demo's own output",
        setup=directory("marked"), out=False),
    row("demo-frames-0", ["demo", "--frames", "0", "--out", "{tmp}/out"], "--frames must be an integer >= 1", out=False),
    row("demo-frames-text", ["demo", "--frames", "x"], "argument --frames", out=False),
    row("view-headless-without-out", ["view", "--headless", "--grid", "6"], "needs --out", out=False),
    row("view-headless-frames-0", ["view", "--headless", "--frames", "0"], "--frames must be"),
    row("view-headless-steps-per-frame-0", ["view", "--headless", "--steps-per-frame", "0"], "--steps-per-frame"),
    row("view-headless-bad-scenario", ["view", "--headless", "--scenario", "nope"], "unknown scenario"),
    row("view-headless-bad-grid", ["view", "--headless", "--grid", "1"], "at least 2"),
    row("view-headless-out-foreign", ["view", "--headless", "--grid", "6", "--out", "{tmp}/d", "--overwrite"],
        "not a warp-paper output directory", setup=directory("foreign"), out=False),
    # -- results that are not finite: the run started, exit 1 --------------------------------
    row("result-e-1e308", small("--set", "material.E=1e308"), "step 0: tri_stress is not finite", code=1),
    row("result-load-1e300", ["run", "--grid", "6", "--steps", "2", "--mode", "elastic", "--quiet", "--set",
                              'load.loads=[{edge="top", force=[0.0, 1e300]}]'], "step 0: tri_stress_tensile is not finite",
        code=1),
    row("result-cst-e-1e308", small("--model", "cst", "--set", "material.E=1e308"), "non-finite displacements", code=1),
]


def substitute(args, tmp: Path, good: Path) -> list:
    keys = {"{tmp}": str(tmp), "{home}": str(tmp / "home"), "{good}": str(good), "{goodrun}": str(good.parent.parent)}
    out = []
    for a in args:
        for k, v in keys.items():
            a = a.replace(k, v)
        out.append(a)
    return out


def tree(root: Path) -> dict:
    """Every entry under ``root``: files by content, links by target, folders by name."""
    out = {}
    for p in sorted(root.rglob("*")):
        key = str(p.relative_to(root))
        out[key] = os.readlink(p) if p.is_symlink() else p.read_bytes() if p.is_file() else "dir"
    return out


def existing_output(out: Path) -> None:
    """A warp-paper output directory from an earlier run, with a file of the user's in it."""
    (out / "states").mkdir(parents=True)
    (out / MARKER).write_text(json.dumps({"command": "run"}))
    (out / "summary.json").write_text("the earlier run")
    (out / "states" / "step_00000.npz").write_text("the earlier state")
    (out / "notes.txt").write_text("mine")


def refuse_to_mesh(*args, **kwargs):
    """Every row is refused before a mesh is made: Triangle never runs (on a hole across the
    outline it would allocate until the machine's memory is gone)."""
    raise AssertionError("Triangle ran for a bad input")


def limit_memory():
    """In the child process: an address-space limit, so that a row that did reach Triangle fails
    with MemoryError instead of exhausting the machine."""
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


MEMORY_LIMIT = 6 * 2 ** 30


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> Path:
    """A valid checkpoint of a torn pull-apart run (read only by the rows)."""
    out = tmp_path_factory.mktemp("good") / "run"
    assert main(["run", "--scenario", "pull-apart", *PAPER_PULL_APART_FLAGS, "--grid", "8", "--steps", "6",
                 "--checkpoint-every", "6",
                 "--out", str(out), "--quiet"]) == 0
    return out / "checkpoints" / "step_00006.npz"


PARAMS = [pytest.param(case, existing, id=f"{name}{'-into-an-existing-out' if existing else ''}")
          for name, case in ROWS for existing in ((False, True) if case.out else (False,))]


@pytest.mark.parametrize("case, existing", PARAMS)
def test_bad_input(case, existing, good, tmp_path, monkeypatch, capsys):
    work = tmp_path / "home" / "projects" / "work"  # '..' is a parent of it, not the home directory
    work.mkdir(parents=True)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.chdir(work)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    held = case.setup(tmp_path, good) if case.setup else None
    monkeypatch.setattr("triangle.triangulate", refuse_to_mesh)
    args = substitute(case.args, tmp_path, good)
    out = tmp_path / "out"
    if case.out:
        if existing:
            existing_output(out)
        args += ["--out", str(out)] + (["--overwrite"] if existing and args[0] != "demo" else [])
    good_before, before = tree(good.parent.parent), tree(tmp_path)
    try:
        code = main(args)
        after = tree(tmp_path)
    finally:
        if held is not None:
            held.release()
    err = capsys.readouterr().err.strip()
    lines = err.splitlines()
    assert code == case.code, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert case.words in lines[0], lines[0]
    assert tree(good.parent.parent) == good_before
    if case.code == 2:
        assert after == before, "bad input must write nothing"
    else:
        assert "error" in json.loads((out / "summary.json").read_text())
        if existing:
            assert (out / "notes.txt").read_text() == "mine"


IN_A_PROCESS = ["grid-not-int", "config-not-utf8", "file-garbage-vtu", "file-garbage-ply", "checkpoint-random",
                "checkpoint-truncated", "grid-100000", "polygon-hole-crossing-the-outline", "out-dot", "result-e-1e308"]


@pytest.mark.parametrize("name", IN_A_PROCESS)
def test_bad_input_in_a_real_process(name, good, tmp_path):
    """The exit code and the stderr a shell sees: one line, no traceback (meshio's sys.exit caught)."""
    case = dict(ROWS)[name]
    work = tmp_path / "home" / "projects" / "work"
    work.mkdir(parents=True)
    if case.setup:
        case.setup(tmp_path, good)
    args = substitute(case.args, tmp_path, good) + (["--out", str(tmp_path / "out")] if case.out else [])
    before = tree(tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "warp_paper", *args], cwd=work, env=env, capture_output=True,
                          text=True, timeout=600, preexec_fn=limit_memory)
    # Warp itself prints a warning about a missing CUDA driver on a machine without a GPU.
    lines = [line for line in proc.stderr.strip().splitlines() if not line.startswith("Warp CUDA warning")]
    assert proc.returncode == case.code, proc.stderr
    assert len(lines) == 1 and case.words in lines[0] and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout == ""
    if case.code == 2:
        assert tree(tmp_path) == before
