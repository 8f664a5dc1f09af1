"""The per-FMU pages and reference results (each in its FMU's folder) and their index in docs/fmus stay
true to the code."""

import numpy as np
import pytest

from pmexo_fmu.docgen.fmu_pages import INDEX, NATIVE, PAGES, ROOT, csv_path, document, index, page_path, reference_result


def test_index_is_current():
    with open(ROOT / INDEX) as fh:
        assert fh.read() == index(), "regenerate with: python -m pmexo_fmu.docgen.fmu_pages"


@pytest.mark.parametrize("name", list(PAGES))
def test_page_is_current(name):
    with open(ROOT / page_path(name)) as fh:
        assert fh.read() == document(name), "regenerate with: python -m pmexo_fmu.docgen.fmu_pages"


@pytest.mark.parametrize("name", list(PAGES))
def test_fmu_reproduces_its_reference_result(fmu_dir, name, request):
    if name in NATIVE:
        request.getfixturevalue("c_binary")  # skips where the build had no C compiler
    ref = np.genfromtxt(ROOT / csv_path(name), delimiter=",", names=True)
    res = reference_result(str(fmu_dir / f"{name}.fmu"), name)
    assert ref.dtype.names == res.dtype.names and len(ref) == len(res) > 50
    for col in ref.dtype.names:
        np.testing.assert_allclose(res[col], ref[col], rtol=1e-9, atol=1e-12, err_msg=col)
    assert any(np.ptp(res[c]) > 0 for c in ref.dtype.names[1:])  # the reference does move
