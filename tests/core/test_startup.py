"""What a fresh process loads: `puppet --help` no numpy or numba, a first pose one compiled kernel.

Speed itself is measured by `puppet bench` (row start-up); these tests check what is
imported and loaded, each in a fresh interpreter.
"""

import json
import subprocess
import sys

import numpy as np

from puppet import rigs


def fresh(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; its last output line is JSON."""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    result: dict = json.loads(res.stdout.strip().splitlines()[-1])
    return result


def test_the_command_line_parser_imports_neither_numpy_nor_numba():
    # What `puppet --help` does: import the package and build every command's parser.
    loaded = fresh(
        "import json, sys\n"
        "import puppet\n"
        "from puppet.cli import build_parser\n"
        "build_parser().format_help()\n"
        "print(json.dumps({m: m in sys.modules for m in ('numpy', 'numba', 'puppet.engine.skeleton')}))\n"
    )
    assert loaded == {"numpy": False, "numba": False, "puppet.engine.skeleton": False}


def test_the_package_names_still_import_on_first_use():
    import puppet
    from puppet.engine.rig import Rig
    from puppet.engine.skeleton import Part, Pose, Skeleton

    assert (puppet.Part, puppet.Pose, puppet.Skeleton, puppet.Rig) == (Part, Pose, Skeleton, Rig)
    assert puppet.rigs is rigs


def test_a_first_world_at_loads_only_world_one_and_later_queries_call_it_directly():
    loaded = fresh(
        "import json\n"
        "from puppet import rigs\n"
        "from puppet.engine import _kernels\n"
        "r = rigs.load('wave')\n"
        "w = r.world_at([0.1, 1.3, 0.4])\n"
        "after_world = sorted(n for n in ('pose_one', 'world_one') if _kernels.loaded(n) is not None)\n"
        "direct = r._query[3] is _kernels.loaded('world_one')\n"
        "p = r.pose_at([0.1, 1.3, 0.4])\n"
        "print(json.dumps({'after_world': after_world, 'direct': direct, 'pose_direct':"
        " r._query[2] is _kernels.loaded('pose_one'), 'same': bool((r.skeleton.world(p) == w).all())}))\n"
    )
    assert loaded == {"after_world": ["world_one"], "direct": True, "pose_direct": True, "same": True}


def test_queries_agree_across_a_repack_before_either_kernel_was_called():
    # A rig packed while the compiled queries were still to be loaded, repacked, then asked.
    a, b = rigs.load("wave"), rigs.load("wave")
    a._packed()
    x = np.array([0.05, 1.25, 0.42])
    a.move_key(0, a.keys[0].position + (0.0, 0.0, 1e-3))
    b.move_key(0, b.keys[0].position + (0.0, 0.0, 1e-3))
    assert np.array_equal(a.world_at(x), b.world_at(x))
    assert np.array_equal(a.pose_at(x).rotations, b.pose_at(x).rotations)
    assert np.array_equal(a.skeleton.world(a.pose_at(x)), a.world_at(x))
