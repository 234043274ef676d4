"""Network behaviour: attention identity at gamma = 0, squashed-Gaussian log-prob, shapes."""

import math

import torch
from dacsac_policy.networks import (
    Actor,
    ActorConfig,
    ConvSelfAttention,
    Encoder,
    EncoderConfig,
    squashed_gaussian_sample,
)


def test_attention_is_identity_at_gamma_zero():
    torch.manual_seed(0)
    layer = ConvSelfAttention(16)
    x = torch.randn(3, 16, 8, 8)
    assert float(layer.gamma.detach()) == 0.0
    assert torch.equal(layer(x), x)
    with torch.no_grad():
        layer.gamma.fill_(0.5)
    assert not torch.allclose(layer(x), x)


def test_attention_matches_explicit_formula():
    torch.manual_seed(1)
    layer = ConvSelfAttention(8, reduction=4)
    with torch.no_grad():
        layer.gamma.fill_(0.7)
    x = torch.randn(2, 8, 4, 4)
    # Q, K, V as explicit 1x1 convolutions built from the fused weights.
    w, bias = layer.qkv.weight, layer.qkv.bias
    d = layer.qk_dim
    conv = lambda lo, hi: torch.nn.functional.conv2d(x, w[lo:hi, :, None, None], bias[lo:hi]).flatten(2)  # noqa: E731
    q, k, v = conv(0, d), conv(d, 2 * d), conv(2 * d, 2 * d + 8)
    a = torch.softmax(torch.einsum("bdi,bdj->bij", q, k), dim=-1)
    rows = a.sum(-1)
    assert torch.allclose(rows, torch.ones_like(rows), atol=1e-6)
    o = torch.einsum("bcj,bij->bci", v, a).reshape(x.shape)
    assert torch.allclose(layer(x), 0.7 * o + x, atol=1e-5)


def test_squashed_gaussian_log_prob_matches_numerical_density():
    # 1-D: density of a = tanh(u), u ~ N(m, s), estimated as dF/da with F the exact CDF.
    m, s = 0.3, 0.8
    mean = torch.tensor([[m]], dtype=torch.float64)
    log_std = torch.tensor([[math.log(s)]], dtype=torch.float64)
    normal = torch.distributions.Normal(
        torch.tensor(m, dtype=torch.float64), torch.tensor(s, dtype=torch.float64)
    )
    for u in (-2.0, -0.5, 0.0, 0.4, 1.7):
        eps = torch.tensor([[(u - m) / s]], dtype=torch.float64)
        a, logp = squashed_gaussian_sample(mean, log_std, eps)
        h = 1e-5
        a0 = float(a)
        cdf = lambda v: normal.cdf(torch.atanh(torch.tensor(v, dtype=torch.float64)))  # noqa: E731
        numeric = (cdf(a0 + h) - cdf(a0 - h)) / (2 * h)
        assert abs(float(logp) - math.log(float(numeric))) < 1e-4, (u, float(logp), math.log(float(numeric)))


def test_squashed_gaussian_log_prob_is_stable_at_saturation():
    mean = torch.tensor([[12.0, -12.0]])
    log_std = torch.tensor([[-5.0, -5.0]])
    a, logp = squashed_gaussian_sample(mean, log_std, torch.zeros(1, 2))
    assert torch.isfinite(logp).all()
    assert (a.abs() <= 1).all()


def test_actor_outputs_within_physical_bounds_and_shapes():
    torch.manual_seed(0)
    cfg = ActorConfig(action_low=(0.5, -1.0), action_high=(2.0, 1.0))
    actor = Actor(cfg)
    depth = torch.rand(5, 1, 32, 32)
    state = torch.randn(5, 2)
    a = actor(depth, state)
    assert a.shape == (5, 2)
    assert (a[:, 0] >= 0.5).all() and (a[:, 0] <= 2.0).all()
    assert (a[:, 1] >= -1.0).all() and (a[:, 1] <= 1.0).all()
    a_norm, logp = actor.sample(actor.encoder(depth, state))
    assert a_norm.shape == (5, 2) and logp.shape == (5,)
    back = actor.to_normalized(actor.to_physical(a_norm))
    assert torch.allclose(back, a_norm, atol=1e-6)


def test_encoder_without_attention_and_sizes():
    enc = Encoder(EncoderConfig(attention=False, input_size=64))
    assert not any("attn" in k for k in enc.state_dict())
    assert enc(torch.rand(2, 1, 64, 64), torch.zeros(2, 2)).shape == (2, enc.out_dim)
