"""Finds the project's data folders (vehicles/, scenarios/, bridges/) from a checkout or an installed wheel."""

from __future__ import annotations

from pathlib import Path

from aerial_tapearm.errors import SpecError

_PACKAGE_DIR = Path(__file__).resolve().parent
_DATA_FOLDERS = ("vehicles", "scenarios", "bridges")


def data_root() -> Path:
    """The folder that holds ``vehicles/``, ``scenarios/`` and ``bridges/``.

    In a source checkout (including an editable install) that is the repository root; in an installed
    wheel the folders are mapped into ``aerial_tapearm/_data``.

    Returns:
        The absolute path of that folder.
    """
    wheel = _PACKAGE_DIR / "_data"
    if (wheel / "vehicles").is_dir():
        return wheel
    checkout = _PACKAGE_DIR.parent
    if (checkout / "vehicles").is_dir():
        return checkout
    raise SpecError(_PACKAGE_DIR, "", "cannot find the data folders (vehicles/, scenarios/, bridges/)")


def data_path(folder: str, *parts: str) -> Path:
    """Path of a file or folder inside one of the data folders.

    Args:
        folder: ``vehicles``, ``scenarios`` or ``bridges``.
        *parts: Path components below it.

    Returns:
        The absolute path (it need not exist).
    """
    if folder not in _DATA_FOLDERS:
        raise ValueError(f"folder must be one of {_DATA_FOLDERS}, got {folder!r}")
    return data_root().joinpath(folder, *parts)


def resolve_model_file(name_or_path: str | Path, filename: str) -> Path:
    """Resolve a model given by name (a folder in ``vehicles/``) or by a path to its file or folder.

    Args:
        name_or_path: ``"test_stand"``, ``"vehicles/test_stand"``, or a path to ``vehicle.toml``/``arm.toml``.
        filename: The file expected in a model folder, ``arm.toml`` or ``vehicle.toml``.

    Returns:
        The path of the file.

    Raises:
        SpecError: Nothing by that name or path exists.
    """
    candidate = Path(name_or_path)
    if candidate.is_file():
        return candidate.resolve()
    if candidate.is_dir() and (candidate / filename).is_file():
        return (candidate / filename).resolve()
    by_name = data_path("vehicles", str(name_or_path), filename)
    if by_name.is_file():
        return by_name
    known = sorted(p.parent.name for p in data_path("vehicles").glob(f"*/{filename}"))
    raise SpecError(name_or_path, "", f"no {filename} there and no model of that name; known: {', '.join(known)}")
