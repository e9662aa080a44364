"""Plain data between the grader and a student's child: round trips, gradients replayed, and
anything that is not plain data refused."""

import io
import pickle

import numpy as np
import pytest
import torch

from mva_tutorial.course import grading_wire as wire


def _round(obj):
    buf = io.BytesIO()
    wire.write_frame(buf, obj)
    buf.seek(0)
    return wire.read_frame(buf)


def test_results_round_trip_as_plain_data():
    result = {"a": torch.arange(3.0), "b": (1, 2.5, "x", None), "c": [np.ones(2)], "d": True}
    back = wire.decode_result(_round(wire.encode_result(result, [])), [])
    assert torch.equal(back["a"], torch.arange(3.0)) and back["b"] == (1, 2.5, "x", None)
    assert isinstance(back["c"][0], np.ndarray) and back["d"] is True


def test_an_object_is_sent_as_its_type_name_never_as_code():
    class Sneaky:
        def __repr__(self):
            return "sneaky"

    back = wire.decode_result(_round(wire.encode_result(Sneaky(), [])), [])
    assert type(back).__name__ == "Sneaky" and repr(back) == "sneaky"
    assert not hasattr(back, "__reduce_ex__") or type(back) is not Sneaky


def test_a_pickled_object_in_a_frame_is_refused():
    class Boom:
        def __reduce__(self):
            return (print, ("ran code",))

    data = pickle.dumps(Boom())
    buf = io.BytesIO(len(data).to_bytes(8, "big") + data)
    with pytest.raises(wire.WireError, match="not plain data"):
        wire.read_frame(buf)


def test_a_cut_frame_and_an_oversized_one_are_refused():
    with pytest.raises(wire.WireError, match="ended"):
        wire.read_frame(io.BytesIO((100).to_bytes(8, "big") + b"abc"))
    with pytest.raises(wire.WireError, match="over the limit"):
        wire.read_frame(io.BytesIO((wire.MAX_FRAME + 1).to_bytes(8, "big")))


@pytest.mark.parametrize("reduce", ["sum", "scalar"])
def test_the_gradient_of_a_sum_or_a_scalar_is_the_students(reduce):
    """float64: the replayed gradient equals the one computed where the function ran."""
    x = torch.randn(4, 3, dtype=torch.float64)
    fn = (lambda t: (t ** 3).sin()) if reduce == "sum" else (lambda t: (t ** 2).sum().sqrt())
    plain, paths = wire.encode_args([x.clone().requires_grad_(True)])
    child_args = plain  # what the child receives
    leaves = wire.set_requires_grad(child_args, paths)
    sent = _round(wire.encode_result(fn(*child_args), leaves))
    leaf = x.clone().requires_grad_(True)
    got = wire.decode_result(sent, [leaf])
    (g,) = torch.autograd.grad(got.sum() if reduce == "sum" else got, leaf)
    ref_leaf = x.clone().requires_grad_(True)
    (ref,) = torch.autograd.grad(fn(ref_leaf).sum(), ref_leaf)
    assert torch.allclose(got.detach(), fn(x)) and torch.allclose(g, ref)


def test_a_result_without_a_graph_stays_without_one():
    leaf = torch.ones(2, requires_grad=True)
    got = wire.decode_result(wire.encode_result(torch.ones(2), [leaf]), [leaf])
    assert not got.requires_grad


def test_a_nan_gradient_does_not_touch_the_value():
    leaf = torch.zeros(2, requires_grad=True)
    plain = {"__kind__": "tensor", "value": torch.ones(2), "graph": True,
             "grad": [torch.full((2,), float("nan"))]}
    got = wire.decode_result(plain, [leaf])
    assert torch.equal(got.detach(), torch.ones(2))
    (g,) = torch.autograd.grad(got.sum(), leaf)
    assert torch.isnan(g).all()
