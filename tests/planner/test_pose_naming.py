"""Pose names (planner.naming) against normals rebuilt from the names themselves.

The oracle here reads a name back into the normal it describes (its sides,
directions and angles), independently of how the module chose it, and checks
that it is within the name's stated precision of the pose's real normal; then
names must be unique, survive float32 noise and translation, and follow a
rotation of the file exactly as the file's axes do.
"""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from manifold3d import CrossSection, Manifold
from scipy.spatial.transform import Rotation

from planner import make_part, stable_poses
from planner.naming import ALIGNED_DEG, pose_names
from tests.generated import convex_polyhedron, to_arrays

SIDES = {"the base": (2, -1), "the top": (2, 1)}
for _k, _l in enumerate("XYZ"):
    SIDES[f"+{_l}"] = (_k, 1)
    SIDES[f"-{_l}"] = (_k, -1)


def side(text: str) -> np.ndarray:
    axis, sign = SIDES[text]
    v = np.zeros(3)
    v[axis] = sign
    return v


def direction(text: str) -> np.ndarray:
    """``+X`` or ``+X+Y`` (halfway)."""
    parts = re.findall(r"[+-][XYZ]", text)
    assert "".join(parts) == text, text
    v = sum(side(p) for p in parts)
    return v / np.linalg.norm(v)


def decode(name: str) -> np.ndarray:
    """The unit normal a name describes (the test's own reading of the rules)."""
    name = re.sub(r" \(#\d+\)$", "", name)
    if m := re.fullmatch(r"on the base \(-Z\)", name):
        return side("the base")
    if m := re.fullmatch(r"on the top \(\+Z\)", name):
        return side("the top")
    if m := re.fullmatch(r"on the ([+-][XY]) side", name):
        return side(m[1])
    if m := re.fullmatch(r"on the 45° chamfer between (the base|the top|[+-][XYZ]) and "
                         r"(the base|the top|[+-][XYZ])", name):
        v = side(m[1]) + side(m[2])
        return v / np.linalg.norm(v)
    if m := re.fullmatch(r"on the rim, ([\d.]+)° from \+([XYZ])", name):
        u = "XYZ".index(m[2])
        a, b = np.eye(3)[u], np.eye(3)[(u + 1) % 3]
        phi = math.radians(float(m[1]))
        return math.cos(phi) * a + math.sin(phi) * b
    m = re.fullmatch(r"tilted ([\d.]+)° from (the base|the top|[+-][XYZ]) toward "
                     r"([+-XYZ]+?)(?:, ([\d.]+)° to ([+-][XYZ]))?", name)
    assert m, f"not a name this test can read: {name!r}"
    theta = math.radians(float(m[1]))
    d = direction(m[3])
    if m[4]:
        lean = math.radians(float(m[4]))
        d = math.cos(lean) * d + math.sin(lean) * side(m[5])
    return math.cos(theta) * side(m[2]) + math.sin(theta) * d


def angle_deg(a, b) -> float:
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


def check_names(normals, names) -> None:
    """Each name within its precision of its normal; all different."""
    assert len(set(names)) == len(names), names
    for n, name in zip(normals, names):
        # The rules snap within ALIGNED_DEG (twice: the side and the lean), and
        # angles are written to 0.05°.
        assert angle_deg(decode(name), n) <= 2 * ALIGNED_DEG + 0.1, (name, n)


def part_of(solid: Manifold, **kw):
    v, t = to_arrays(solid)
    return make_part(v, t, **kw)


def chamfered_block(angle_deg_: float = 45.0) -> Manifold:
    """A 4 x 3 x 2 block with the +X top edge cut off at ``angle_deg_`` from the top."""
    t = math.radians(angle_deg_)
    n = np.array([math.sin(t), 0.0, math.cos(t)])  # the chamfer's outward normal
    through = np.array([1.5, 0.0, 2.0])  # a wide chamfer: the COG projects into it
    return Manifold.cube((4.0, 3.0, 2.0)).trim_by_plane(tuple(-n), float(-n @ through))


def disc(n: int = 36, radius: float = 5.0, thickness: float = 1.0) -> Manifold:
    phi = 2 * np.pi * (np.arange(n) + 0.5) / n
    polygon = np.column_stack([radius * np.cos(phi), radius * np.sin(phi)])
    return Manifold.extrude(CrossSection([polygon]), thickness)


def test_box_rests_on_its_six_sides():
    names = [p.name for p in stable_poses(part_of(Manifold.cube((3.0, 2.0, 1.0))))]
    assert sorted(names) == sorted(["on the base (-Z)", "on the top (+Z)", "on the +X side",
                                    "on the -X side", "on the +Y side", "on the -Y side"])


@pytest.mark.parametrize("tilt", [45.0, 30.0, 12.5])
def test_chamfer_is_named_by_its_angle(tilt):
    poses = stable_poses(part_of(chamfered_block(tilt)))
    names = [p.name for p in poses]
    check_names([p.normal for p in poses], names)
    # The chamfer's normal is tilted from the top toward +X by tilt degrees.
    want = (np.array([math.sin(math.radians(tilt)), 0, math.cos(math.radians(tilt))]))
    (chamfer,) = [p for p in poses if angle_deg(p.normal, want) < 1e-6]
    expected = ("on the 45° chamfer between the top and +X" if tilt == 45.0 else
                f"tilted {tilt:g}° from the top toward +X")
    assert chamfer.name == expected


def test_disc_on_its_rim():
    n = 36
    poses = stable_poses(part_of(disc(n)))
    names = [p.name for p in poses]
    check_names([p.normal for p in poses], names)
    rim = sorted(name for name in names if name.startswith("on the rim"))
    assert len(rim) == n
    # Corners at 5°, 15°, ...: faces facing 0°, 10°, ..., each rim angle once.
    angles = sorted(float(re.search(r"([\d.]+)°", name)[1]) for name in rim)
    np.testing.assert_allclose(angles, 10.0 * np.arange(n), atol=0.05)
    assert {"on the base (-Z)", "on the top (+Z)"} <= set(names)


def test_names_are_unique_and_readable_on_random_convex_parts():
    rng = np.random.default_rng(9)
    for _ in range(12):
        v, t = convex_polyhedron(rng, 30)
        rot = Rotation.random(random_state=rng).as_matrix()
        poses = stable_poses(make_part(v @ rot.T + rng.uniform(-50, 50, 3), t))
        check_names([p.normal for p in poses], [p.name for p in poses])


def test_names_survive_float32_noise_and_translation():
    v, t = to_arrays(chamfered_block(30.0) - Manifold.cylinder(3.0, 0.5).translate((1, 1.5, -0.5)))
    names = [p.name for p in stable_poses(make_part(v, t))]
    rng = np.random.default_rng(3)
    far = (v + np.array([1e3, -2e3, 5e2])).astype(np.float32).astype(float)
    far += rng.uniform(-1, 1, far.shape) * 1e-7 * 4.0  # float32 noise at the part's size
    assert sorted(p.name for p in stable_poses(make_part(far, t))) == sorted(names)


def test_quarter_turns_permute_the_sides_names():
    """A quarter turn about Z takes +X to +Y, +Y to -X: the names follow, base and top stay."""
    v, t = to_arrays(chamfered_block(30.0))
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    before = {p.name for p in stable_poses(make_part(v, t))}
    after = {p.name for p in stable_poses(make_part(v @ quarter.T, t))}
    swap = {"+X": "+Y", "+Y": "-X", "-X": "-Y", "-Y": "+X"}
    assert after == {re.sub(r"[+-][XY]", lambda m: swap[m[0]], name) for name in before}
    assert "tilted 30° from the top toward +Y" in after


def test_spin_about_z_keeps_the_base_the_top_and_the_tilts_from_them():
    """The rule is not rotation-invariant (it names the file's sides) but a spin about Z
    keeps every pose's angle from the base or the top."""
    v, t = to_arrays(chamfered_block(20.0))
    spin = Rotation.from_euler("z", 37.0, degrees=True).as_matrix()
    before = stable_poses(make_part(v, t))
    after = stable_poses(make_part(v @ spin.T, t))
    assert len(before) == len(after)
    for p in before:
        (q,) = [q for q in after if angle_deg(q.normal, spin @ p.normal) < 1e-6]
        if p.name.startswith(("on the base", "on the top")):
            assert q.name == p.name
        m = re.match(r"tilted ([\d.]+)° from the (top|base)", p.name)
        if m:
            assert q.name.startswith(f"tilted {m[1]}° from the {m[2]}"), (p.name, q.name)


def test_clashing_names_get_more_digits_then_the_pose_number():
    tiny = math.radians(0.01)
    normals = np.array([[math.sin(0.3), 0, -math.cos(0.3)],
                        [math.sin(0.3 + tiny), 0, -math.cos(0.3 + tiny)],
                        [0, 0, 1.0], [0, 0, 1.0]])
    names = pose_names(normals)
    assert len(set(names)) == 4
    assert names[0].startswith("tilted 17.19") and names[1].startswith("tilted 17.2")
    assert names[2:] == ["on the top (+Z) (#3)", "on the top (+Z) (#4)"]


def test_bundled_parts_have_unique_names():
    from planner import load_part
    from tests.conftest import sample_part_path

    for name in ("angle_block.STL", "cylinder.stl", "featuretype.STL", "idler_riser.STL",
                 "plate_holes.STL", "20mm-xyz-cube.stl"):
        poses = stable_poses(load_part(sample_part_path(name)))
        check_names([p.normal for p in poses], [p.name for p in poses])


def test_a_tie_between_two_sides_is_not_flipped_by_noise():
    """Equally near the base and +X (and leaning to +Y): float32 noise must not choose."""
    rng = np.random.default_rng(5)
    n = np.array([1.0, 0.3, -1.0]) / np.linalg.norm([1.0, 0.3, -1.0])
    names = {pose_names([n + rng.normal(0, 1e-7, 3)])[0] for _ in range(200)}
    assert len(names) == 1, names
    (name,) = names
    assert name.startswith("tilted 46.") and "from the base" in name
    check_names([n], [name])
