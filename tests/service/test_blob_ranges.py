"""The Range header parser of the downloads, on any input (no server)."""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from microbake.service.problems import ApiError
from microbake.service.routes._blobs import byte_range

sizes = st.integers(min_value=0, max_value=10**6)
positions = st.integers(min_value=0, max_value=2 * 10**6)


def outcome(header: str, size: int) -> tuple[int, int] | str | None:
    try:
        return byte_range(header, size)
    except ApiError as e:
        assert e.status == 416 and e.headers == {"Content-Range": f"bytes */{size}"}
        return "416"


@given(st.text(max_size=40), sizes)
def test_any_header_is_a_range_inside_the_blob_the_whole_blob_or_416(header: str, size: int) -> None:
    got = outcome(header, size)
    if isinstance(got, tuple):
        start, stop = got
        assert 0 <= start < stop <= size


@given(positions, st.one_of(st.none(), positions), sizes)
def test_first_last_ranges(first: int, last: int | None, size: int) -> None:
    header = f"bytes={first}-" + ("" if last is None else str(last))
    got = outcome(header, size)
    if last is not None and last < first:
        assert got is None  # malformed: ignored
    elif first >= size:
        assert got == "416"
    else:
        assert got == (first, size if last is None else min(last, size - 1) + 1)


@given(positions, sizes)
def test_suffix_ranges(n: int, size: int) -> None:
    got = outcome(f"bytes=-{n}", size)
    assert got == ("416" if n == 0 or size == 0 else (max(0, size - n), size))


def test_what_is_ignored() -> None:
    for header in (None, "", "bytes=", "bytes=-", "bytes=0-1,2-3", "pages=0-1", "bytes=a-b", "bytes=\u0661-\u0662"):
        assert byte_range(header, 100) is None, header
    # positions of any length (int() of thousands of digits would raise): past the end, or clamped
    assert outcome("bytes=" + "9" * 5000 + "-", 100) == "416"
    assert outcome("bytes=3-" + "9" * 5000, 100) == (3, 100)
    assert outcome("bytes=-" + "9" * 5000, 100) == (0, 100)
