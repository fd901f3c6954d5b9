"""The collision meshes a URDF names, by link: found before Pinocchio loads them, named when they fail.

Pinocchio's errors name a mesh's path only (or, for an unreadable file, the mesh loader's source line); a
robot's author wants the link. :func:`check_collision_meshes` refuses a URDF whose collision mesh is missing,
naming the link and where the file was looked for; :func:`mesh_load_error` turns a loader's error on one that
exists into one naming the link.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from pathlib import Path

from robots.errors import RobotModelError

__all__ = ["CollisionMesh", "check_collision_meshes", "collision_meshes", "mesh_load_error"]

_PACKAGE = "package://"
_FILE = "file://"
_LOADER_CONTEXT = ("From file:", "in function:", "at line:", "Hint:")  # coal's lines about itself


@dataclass(frozen=True)
class CollisionMesh:
    """One collision mesh of a URDF: its link, the ``filename`` as written and the file it resolves to."""

    link: str
    filename: str
    path: Path


def collision_meshes(urdf_path: Path, package_root: Path) -> tuple[CollisionMesh, ...]:
    """The collision meshes of a URDF, in file order.

    ``package://NAME/rest`` resolves to ``package_root / NAME / rest`` (the folder that holds the robots'
    packages), ``file://`` to its path, anything else to a path relative to the URDF's folder.

    Raises:
        RobotModelError: The URDF is not well-formed XML, or a mesh has no ``filename``.
    """
    try:
        root = ElementTree.parse(urdf_path).getroot()
    except (ElementTree.ParseError, OSError) as error:
        raise RobotModelError(f"{urdf_path}: cannot read the URDF: {error}") from error
    meshes = []
    for link in root.iter("link"):
        name = link.get("name", "?")
        for mesh in link.findall("collision/geometry/mesh"):
            filename = mesh.get("filename")
            if not filename:
                raise RobotModelError(
                    f"{urdf_path}: link {name!r}: a collision mesh without a filename (expected a file path)"
                )
            meshes.append(CollisionMesh(name, filename, _resolve(filename, urdf_path, package_root)))
    return tuple(meshes)


def check_collision_meshes(urdf_path: Path, package_root: Path) -> tuple[CollisionMesh, ...]:
    """The collision meshes, each checked to be a file.

    Raises:
        RobotModelError: Naming the first link whose collision mesh is missing and where it was looked for.
    """
    meshes = collision_meshes(urdf_path, package_root)
    for mesh in meshes:
        if not mesh.path.is_file():
            raise RobotModelError(
                f"{urdf_path.name}: link {mesh.link!r}: collision mesh {mesh.filename!r} not found "
                f"(expected a file at {mesh.path})"
            )
    return meshes


def mesh_load_error(
    urdf_path: Path, meshes: tuple[CollisionMesh, ...], error: Exception
) -> RobotModelError | None:
    """The error naming the link whose mesh the loader's ``error`` is about, or ``None`` if it names none."""
    message = str(error)
    for mesh in meshes:
        if str(mesh.path) in message or mesh.filename in message:
            why = "; ".join(
                line.strip()
                for line in message.splitlines()
                if line.strip() and not line.startswith(_LOADER_CONTEXT)
            )
            return RobotModelError(
                f"{urdf_path.name}: link {mesh.link!r}: cannot read collision mesh {mesh.filename!r} "
                f"(expected a mesh file the loader reads, such as STL, OBJ or DAE): {why}"
            )
    return None


def _resolve(filename: str, urdf_path: Path, package_root: Path) -> Path:
    if filename.startswith(_PACKAGE):
        return package_root / filename[len(_PACKAGE) :]
    if filename.startswith(_FILE):
        return Path(filename[len(_FILE) :])
    path = Path(filename)
    return path if path.is_absolute() else urdf_path.parent / path
