"""FailureNet / MLP architectures: exact parameter counts and the CfC batching trap."""
import numpy as np
import pytest
import torch

from intersection_manager.models import MODEL_KINDS, build_model, count_parameters

torch.set_num_threads(1)


def test_parameter_counts_match_the_paper():
    # hand-computed: LSTM(3,64) = 4*64*(3+64) + 2*4*64 = 17,664; decoder 64-64-64-1 = 4,160*2 + 65
    decoder = 2 * (64 * 64 + 64) + 65
    assert decoder == 8385
    expected = {"lstm": 4 * 64 * 67 + 8 * 64 + decoder,
                "gru": 3 * 64 * 67 + 6 * 64 + decoder,
                "mlp": 60 * 64 + 64 + 64 * 64 + 64 + 65,
                "speed-mlp": 20 * 64 + 64 + 64 * 64 + 64 + 65,
                "fft-mlp": 30 * 64 + 64 + 64 * 64 + 64 + 65}
    assert expected == {"lstm": 26049, "gru": 21633, "mlp": 8129, "speed-mlp": 5569, "fft-mlp": 6209}
    for kind, n in expected.items():
        assert count_parameters(build_model(kind, L=20)) == n, kind


def test_cfc_core_has_the_paper_count_plus_a_linear_readout():
    model = build_model("cfc", L=20)
    assert count_parameters(model.cfc) == 1936
    assert count_parameters(model) == 1936 + 16 + 1


@pytest.mark.parametrize("kind", MODEL_KINDS)
def test_forward_gives_one_logit_per_window(kind):
    model = build_model(kind, L=20).eval()
    shape = {"lstm": (20, 3), "gru": (20, 3), "cfc": (20, 3), "mlp": (60,), "speed-mlp": (20,), "fft-mlp": (30,)}[kind]
    out = model(torch.randn(7, *shape))
    assert out.shape == (7,)
    assert torch.isfinite(out).all()


def test_cfc_batch_output_equals_per_sample_output():
    torch.manual_seed(0)
    model = build_model("cfc", L=20).eval()
    x = torch.randn(9, 20, 3)
    with torch.no_grad():
        batched = model(x)
        single = torch.stack([model(x[i:i + 1])[0] for i in range(len(x))])
    assert torch.allclose(batched, single, atol=1e-6)
    assert batched.std() > 1e-4  # the windows give different outputs (not a constant)


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown model type 'transformer'"):
        build_model("transformer")
