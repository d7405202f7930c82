"""The .bary reader and validator against ../shared/vectors/bary (NVIDIA-written files)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from microbake import bary

# NVIDIA's verdict in invalid/README -> the error codes our validator must report for it.
VERDICT_CODES = {
    "rejected: version format": {"magic"},
    "rejected: version": {"version"},
    "rejected: file size": {"file_size"},
    "rejected: offset": {"property_offset"},
    "rejected: size (Values)": {"values_size"},
    "rejected: alignment": {"value_alignment"},
    "rejected: range": {"triangle_range"},
    "rejected: missing histograms / alignment": {"missing_histograms", "value_alignment"},
    "**accepted** by NVIDIA; our strict check must flag the bytes after totalByteSize": set(),
}


def readme_verdicts(vectors: Path) -> dict[str, str]:
    text = (vectors / "bary" / "README.md").read_text()
    section = text.split("`invalid/`", 1)[1]
    rows = re.findall(r"^\| (\w+) \| (.+?) \|$", section, flags=re.M)
    return {name: verdict for name, verdict in rows if name != "file"}


def valid_files(vectors: Path) -> list[Path]:
    return sorted((vectors / "bary" / "valid").glob("*.bary"))


def test_readme_covers_every_invalid_file(vectors: Path) -> None:
    files = {p.stem for p in (vectors / "bary" / "invalid").glob("*.bary")}
    verdicts = readme_verdicts(vectors)
    assert set(verdicts) == files
    assert set(verdicts.values()) <= set(VERDICT_CODES)


def test_valid_files_pass_strict(vectors: Path) -> None:
    files = valid_files(vectors)
    assert len(files) == 7
    for path in files:
        assert bary.validate(path) == [], path.name
        bary.open(path, strict=True)


def test_valid_files_reserialize_byte_identically(vectors: Path) -> None:
    for path in valid_files(vectors):
        data = path.read_bytes()
        f = bary.from_bytes(data, strict=True)
        assert f.to_bytes() == data, path.name


def test_valid_files_rebuild_from_arrays(vectors: Path) -> None:
    # Not the raw property bytes: the parsed arrays, through build().
    for path in valid_files(vectors):
        data = path.read_bytes()
        f = bary.open(path)
        vi = f.values_info
        assert vi is not None and f.values is not None
        mesh = {}
        for name in ("MeshDisplacementDirections", "MeshDisplacementDirectionBounds", "MeshTriangleFlags"):
            e = f.element_info(name)
            if e is not None:
                mesh[name] = (e.format, f.array(name))
        mm = f.triangle_min_maxs
        rebuilt = bary.build(
            values=f.values,
            value_format=vi.format,
            value_layout=vi.layout,
            value_frequency=vi.frequency,
            value_alignment=vi.byte_alignment,
            groups=f.groups,
            triangles=f.triangles,
            min_maxs=mm,
            histogram_entries=f.histogram_entries,
            group_histograms=f.group_histograms,
            mesh=mesh,
        )
        assert rebuilt == data, path.name


@pytest.mark.parametrize(
    "name",
    [
        "bad_magic",
        "bad_version_digit",
        "bad_totalbytesize",
        "bad_property_offset",
        "bad_valuecount",
        "bad_value_alignment",
        "bad_triangle_range",
        "bad_group_valuecount",
        "bad_triangle_subdiv",
        "bad_format_dispc1_claim",
        "trailing_bytes",
    ],
)
def test_invalid_file_verdict(vectors: Path, name: str) -> None:
    verdict = readme_verdicts(vectors)[name]
    expected = VERDICT_CODES[verdict]
    problems = bary.validate(vectors / "bary" / "invalid" / f"{name}.bary")
    errors = {p.code for p in problems if p.severity == "error"}
    assert expected <= errors, (name, problems)
    if not expected:  # accepted by NVIDIA: no error, but the strict check flags it
        assert errors == set()
        assert [p.code for p in problems] == ["trailing_bytes"]
        bary.open(vectors / "bary" / "invalid" / f"{name}.bary")
        with pytest.raises(bary.BaryError, match="trailing_bytes"):
            bary.open(vectors / "bary" / "invalid" / f"{name}.bary", strict=True)
    else:
        with pytest.raises(bary.BaryError) as info:
            bary.open(vectors / "bary" / "invalid" / f"{name}.bary")
        assert {p.code for p in info.value.problems} >= expected


def test_problem_fields_name_the_place(vectors: Path) -> None:
    (p,) = bary.validate(vectors / "bary" / "invalid" / "bad_triangle_range.bary")
    assert (p.code, p.severity, p.property, p.group, p.triangle) == (
        "triangle_range",
        "error",
        "Triangles",
        0,
        1,
    )
    assert (p.value, p.expected) == (31, 30)
    assert "triangle 1" in p.message and "30" in p.message


def test_every_problem_is_reported_not_just_the_first(vectors: Path) -> None:
    codes = [p.code for p in bary.validate(vectors / "bary" / "invalid" / "bad_format_dispc1_claim.bary")]
    assert {"value_alignment", "missing_histograms", "block_format"} <= set(codes)
    assert codes.count("block_format") == 2  # one per triangle


def test_views_read_the_annotated_values(vectors: Path) -> None:
    f = bary.open(vectors / "bary" / "valid" / "disp_r11_bird_lvl2_2tri.bary")
    assert f.values is not None and f.values.dtype.str == "<u2"
    assert f.values[:8].tolist() == [1416, 736, 860, 1236, 1426, 1768, 1368, 1705]
    assert f.triangle_min_maxs is not None
    assert f.triangle_min_maxs.tolist() == [[736, 1801], [700, 1426]]
    assert f.triangles is not None
    assert f.triangles["values_offset"].tolist() == [0, 15]
    g = bary.open(vectors / "bary" / "valid" / "disp_dispc1_bird_lvl3_2tri.bary")
    assert g.values_info == bary.ValuesInfo(bary.Format.DISPC1_R11_UNORM_BLOCK, 2, 1, 128, 1, 128)
    assert g.values is not None and bytes(g.values[:4]) == bytes.fromhex("880517d7")
    assert g.histogram_entries is not None
    assert g.histogram_entries.tolist() == [(2, 3, 1)]
    m = bary.open(vectors / "bary" / "valid" / "disp_r11_bird_lvl2_2tri_meshprops.bary")
    d = m.array("MeshDisplacementDirections")
    assert d is not None and d.shape == (4, 3) and d.dtype.str == "<f4"
