"""``robots.urdf_meshes``: a URDF's collision meshes by link, and errors that name the link."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import robots.model as robot_model
from robots.errors import RobotModelError
from robots.model import RobotModel, model_files
from robots.registry import robot_description
from robots.urdf_meshes import collision_meshes

GO2 = robot_description("go2")


def _go2_urdf_with(tmp_path: Path, monkeypatch, old: str, new: str) -> None:
    """Go2's URDF with one collision mesh's filename replaced, loaded in its place by RobotModel."""
    urdf, srdf, root = model_files(GO2)
    text = urdf.read_text()
    if old not in text:
        raise AssertionError(f"{old} is not in Go2's URDF")
    changed = tmp_path / "go2.urdf"
    changed.write_text(text.replace(old, new, 1))
    monkeypatch.setattr(robot_model, "model_files", lambda description: (changed, srdf, root))


def _first_calf_mesh() -> tuple[str, str]:
    urdf, _, root = model_files(GO2)
    calf = next(m for m in collision_meshes(urdf, Path(root)) if m.link.endswith("calf"))
    return calf.link, calf.filename


def test_every_packaged_robots_collision_meshes_resolve_to_files():
    for robot_id in ("anymal_c", "go2", "anymal_b"):
        urdf, _, root = model_files(robot_description(robot_id))
        meshes = collision_meshes(urdf, Path(root))
        assert all(mesh.path.is_file() for mesh in meshes), robot_id
        assert meshes or robot_id != "go2", robot_id  # the ANYmals' collisions are primitives


def test_a_missing_collision_mesh_names_its_link_and_where_it_was_looked_for(tmp_path, monkeypatch):
    link, filename = _first_calf_mesh()
    _go2_urdf_with(tmp_path, monkeypatch, filename, filename.replace(".stl", "_gone.stl"))
    with pytest.raises(
        RobotModelError, match=rf"link '{link}': collision mesh .*_gone\.stl' not found"
    ) as caught:
        RobotModel(GO2)
    assert "expected a file at" in str(caught.value)


def test_an_unreadable_collision_mesh_names_its_link(tmp_path, monkeypatch):
    link, filename = _first_calf_mesh()
    garbage = tmp_path / "garbage.stl"
    garbage.write_text("not a mesh\n")
    _go2_urdf_with(tmp_path, monkeypatch, f'"{filename}"', f'"{garbage}"')
    with pytest.raises(RobotModelError, match=rf"link '{link}': cannot read collision mesh") as caught:
        RobotModel(GO2)
    message = str(caught.value)
    assert "expected a mesh file" in message and "garbage.stl" in message
    assert not re.search(r"From file:|at line:", message)  # the loader's own source lines are dropped


def test_a_urdf_that_is_not_xml_is_refused(tmp_path):
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot><link name='a'>")
    with pytest.raises(RobotModelError, match="cannot read the URDF"):
        collision_meshes(broken, tmp_path)


def test_a_mesh_without_a_filename_names_its_link(tmp_path):
    urdf = tmp_path / "r.urdf"
    urdf.write_text(
        "<robot><link name='shin'><collision><geometry><mesh/></geometry></collision></link></robot>"
    )
    with pytest.raises(RobotModelError, match="link 'shin': a collision mesh without a filename"):
        collision_meshes(urdf, tmp_path)


def test_relative_and_file_urls_resolve(tmp_path):
    urdf = tmp_path / "r.urdf"
    urdf.write_text(
        "<robot><link name='a'><collision><geometry><mesh filename='m/a.stl'/></geometry></collision></link>"
        f"<link name='b'><collision><geometry><mesh filename='file://{tmp_path}/b.stl'/></geometry>"
        "</collision></link></robot>"
    )
    a, b = collision_meshes(urdf, tmp_path / "packages")
    assert (a.link, a.path) == ("a", tmp_path / "m" / "a.stl")
    assert (b.link, b.path) == ("b", tmp_path / "b.stl")
