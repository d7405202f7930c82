"""Job params are strict: nothing is coerced, numbers are finite."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from microbake.api.models import normalise_params


@pytest.mark.parametrize(
    ("kind", "params", "field", "error"),
    [
        ("omm", {"level": True}, "level", "int_type"),
        ("omm", {"level": "4"}, "level", "int_type"),
        ("omm", {"level": 4.0}, "level", "int_type"),
        ("omm", {"max_level": False}, "max_level", "int_type"),
        ("omm", {"mips": "2"}, "mips", "int_type"),
        ("omm", {"auto": 1}, "auto", "bool_type"),
        ("omm", {"dedup": "false"}, "dedup", "bool_type"),
        ("omm", {"format": True}, "format", "literal_error"),
        ("omm", {"format": "4"}, "format", "literal_error"),
        ("omm", {"texels_per_microtri": math.inf}, "texels_per_microtri", "finite_number"),
        ("omm", {"texels_per_microtri": "2.5"}, "texels_per_microtri", "float_type"),
        ("omm", {"texels_per_microtri": True}, "texels_per_microtri", "float_type"),
        ("omm", {"cutoff": math.nan}, "cutoff", "finite_number"),
        ("omm", {"max_array_bytes": -math.inf}, "max_array_bytes", "int_type"),
        ("dmm-compress", {"psnr": math.inf}, "psnr", "finite_number"),
        ("dmm-compress", {"psnr": math.nan}, "psnr", "finite_number"),
        ("dmm-compress", {"max_error": "3"}, "max_error", "int_type"),
        ("dmm-compress", {"lossless_boundary": 1}, "lossless_boundary", "bool_type"),
        ("validate", {"strict": "yes"}, "strict", "bool_type"),
    ],
)
def test_wrong_types_and_non_finite_numbers_are_rejected(kind: str, params: dict, field: str, error: str) -> None:
    with pytest.raises(ValidationError) as e:
        normalise_params(kind, params)
    (err,) = e.value.errors()
    assert err["loc"] == (field,) and err["type"] == error


def test_right_types_are_accepted_and_normalised() -> None:
    omm = normalise_params("omm", {"level": 6, "format": 2, "texels_per_microtri": 3, "cutoff": 0.25, "auto": False})
    assert omm["level"] == 6 and omm["format"] == 2 and omm["cutoff"] == 0.25
    assert omm["texels_per_microtri"] == 3.0 and isinstance(omm["texels_per_microtri"], float)  # an int is a number
    assert omm == normalise_params("omm", omm)  # normalised params validate as they are
    assert normalise_params("dmm-compress", {"psnr": 45})["psnr"] == 45.0
    assert normalise_params("validate", {}) == {"strict": True}
