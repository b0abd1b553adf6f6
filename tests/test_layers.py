"""PolynomialOperatorLayer: brute-force rule outputs and type reduction, gradcheck, TorchScript, and
GP-IT2PFL rebuilt from the public blocks."""

import itertools

import pytest
import torch
from torch import Tensor, nn

from torch_it2pf.membership import FCMMembership, GaussianIT2Membership, normalized_firing
from torch_it2pf.models import GPIT2PFL, GPIT2PFLConfig
from torch_it2pf.optim import RLSDFFOptimizer
from torch_it2pf.polynomial import (
    LayerOutput,
    PolynomialOperatorLayer,
    linear_regressor,
    polynomial_regressor,
)
from torch_it2pf.synthetic import make_coupled_limb_benchmark
from torch_it2pf.type_reduction import TYPE_REDUCTION_METHODS

F64 = torch.float64
DT = 0.01


def _inputs(seed: int, batch: tuple[int, ...], n: int, l: int):
    gen = torch.Generator().manual_seed(seed)
    z, v, a = torch.randn(3, *batch, n, generator=gen, dtype=F64).unbind(0)
    lower = 0.6 * torch.rand(*batch, l, generator=gen, dtype=F64)
    upper = lower + 0.4 * torch.rand(*batch, l, generator=gen, dtype=F64) + 0.01
    return z, v, a, lower, upper


def _layer(n: int, p: int, l: int, seed: int, **kwargs) -> PolynomialOperatorLayer:
    layer = PolynomialOperatorLayer(n, p, l, **kwargs)
    with torch.no_grad():
        layer.consequents.copy_(
            torch.randn(
                layer.consequents.shape, dtype=F64, generator=torch.Generator().manual_seed(seed)
            )
        )
    return layer


def _vertex_interval(y: Tensor, lower: Tensor, upper: Tensor) -> tuple[Tensor, Tensor]:
    """Min and max of sum w y / sum w over every vertex of the firing box (brute force)."""
    values = []
    for choice in itertools.product((0, 1), repeat=y.shape[-1]):
        pick = torch.tensor(choice, dtype=torch.bool)
        w = torch.where(pick, upper, lower)
        values.append((w * y).sum(-1) / w.sum(-1))
    stacked = torch.stack(values, -1)
    return stacked.amin(-1), stacked.amax(-1)


@pytest.mark.parametrize("method", TYPE_REDUCTION_METHODS)
def test_rule_outputs_and_reduction_match_brute_force(method):
    n, p, l = 2, 3, 4
    z, v, a, lower, upper = _inputs(0, (5, 6), n, l)
    temperature = 0.01 if method == "soft" else None
    layer = _layer(n, p, l, 1, reducer=method, temperature=temperature)
    out = layer(z, v, a, lower, upper)
    assert isinstance(out, LayerOutput)
    assert out.rule_outputs.shape == (5, 6, p, l) and out.y.shape == (5, 6, p)
    regressors = polynomial_regressor(z, v, a, 2, bias=True)
    torch.testing.assert_close(layer.regressor(z, v, a), regressors, rtol=0, atol=0)
    h = layer.consequents.detach()
    for j in range(l):  # y^j = H^j Z_i, rule by rule
        expected = (h[j] @ regressors.unsqueeze(-1)).squeeze(-1)
        torch.testing.assert_close(out.rule_outputs[..., j].detach(), expected, rtol=0, atol=1e-12)
    y_l, y_r = _vertex_interval(out.rule_outputs.detach(), lower.unsqueeze(-2), upper.unsqueeze(-2))
    if method == "soft":  # inside the exact interval, within tau log(R + 1) of its ends
        slack = 0.01 * torch.log(torch.tensor(l + 1.0, dtype=F64))
        assert bool((out.y_lower >= y_l - 1e-12).all() and (out.y_lower <= y_l + slack).all())
        assert bool((out.y_upper <= y_r + 1e-12).all() and (out.y_upper >= y_r - slack).all())
    else:
        torch.testing.assert_close(out.y_lower.detach(), y_l, rtol=0, atol=1e-12)
        torch.testing.assert_close(out.y_upper.detach(), y_r, rtol=0, atol=1e-12)
    torch.testing.assert_close(out.y, 0.5 * (out.y_lower + out.y_upper), rtol=0, atol=0)


def test_type1_firing_gives_the_normalised_weighted_average():
    z, v, a, lower, _ = _inputs(2, (40,), 3, 3)
    layer = _layer(3, 2, 3, 3, bias=False, terms=("zz", "zv"))
    out = layer(z, v, None, lower, lower)  # terms without "za": no acceleration needed
    lam = lower / lower.sum(-1, keepdim=True)
    expected = (out.rule_outputs * lam.unsqueeze(-2)).sum(-1)
    torch.testing.assert_close(out.y, expected, rtol=0, atol=1e-12)


def test_gradcheck_through_the_layer_with_the_soft_reducer():
    n, p, l = 2, 2, 3
    z, v, a, lower, upper = _inputs(4, (4,), n, l)
    layer = _layer(n, p, l, 5, degree=1, reducer="soft", temperature=0.3)
    h = layer.consequents.detach().clone()

    def f(h, z, v, a, lower, gap):
        return layer(z, v, a, lower, lower + gap, consequents=h).y

    args = (h, z, v, a, lower, upper - lower)
    args = tuple(t.clone().requires_grad_(True) for t in args)
    assert torch.autograd.gradcheck(f, args, eps=1e-6, atol=1e-8, rtol=1e-6)
    # and through the temperature parameter of the reducer
    out = layer(z, v, a, lower, upper).y.sum()
    (grad,) = torch.autograd.grad(out, layer.type_reducer.raw_temperature)
    step = 1e-6
    with torch.no_grad():
        layer.type_reducer.raw_temperature += step
        up = layer(z, v, a, lower, upper).y.sum()
        layer.type_reducer.raw_temperature -= 2 * step
        down = layer(z, v, a, lower, upper).y.sum()
        layer.type_reducer.raw_temperature += step
    assert float(grad) == pytest.approx(float(up - down) / (2 * step), rel=1e-6)


def test_adam_through_the_soft_reducer_fits_a_rule_base():
    n, p, l = 2, 1, 3
    z, v, a, lower, upper = _inputs(6, (200,), n, l)
    teacher = _layer(n, p, l, 7, degree=1, reducer="exact")
    with torch.no_grad():
        target = teacher(z, v, a, lower, upper).y
    student = PolynomialOperatorLayer(n, p, l, degree=1, reducer="soft", temperature=0.01)
    optimizer = torch.optim.Adam(student.parameters(), lr=0.05)
    first = None
    for _ in range(300):
        optimizer.zero_grad()
        loss = (student(z, v, a, lower, upper).y - target).square().mean()
        loss.backward()
        optimizer.step()
        first = float(loss.detach()) if first is None else first
    assert float(loss.detach()) < 1e-2 * first


class CustomIT2(nn.Module):
    """The notebook's model: Gaussian IT2 memberships + polynomial-operator layer + soft KM."""

    def __init__(self, centers: Tensor, n_outputs: int) -> None:
        super().__init__()
        self.membership = GaussianIT2Membership(centers, 1.0, 0.3)
        self.rules = PolynomialOperatorLayer(
            centers.shape[1], n_outputs, centers.shape[0], reducer="soft", temperature=0.05
        )

    def forward(self, z: Tensor, v: Tensor, a: Tensor) -> Tensor:
        lower, upper = self.membership(z)
        return self.rules(z, v, a, lower, upper).y


def test_custom_model_fits_by_rls_scripts_and_exports(tmp_path):
    gen = torch.Generator().manual_seed(8)
    z, v, a = torch.randn(3, 300, 2, generator=gen, dtype=F64).unbind(0)
    # degree 2: <z, alpha> entries are z_g + alpha_p, so the regressor spans z, v and a
    y = torch.stack([z[:, 0] + 0.5 * v[:, 1] - a[:, 0], 2.0 * z[:, 1] + a[:, 1]], -1)
    model = CustomIT2(torch.randn(4, 2, generator=gen, dtype=F64), 2)
    optimizer = RLSDFFOptimizer([model.rules.consequents], beta0=1.0, beta_star=0.0, delta=1e3)
    with torch.no_grad():
        optimizer.step(model.rules.regressor(z, v, a), y, normalized_firing(*model.membership(z)))
    with torch.no_grad():
        eager = model(z, v, a)
    # every rule finds the (global) law, up to the bias of the prior P0 = delta I
    assert float((eager - y).abs().max()) < 1e-3
    scripted = torch.jit.script(model)
    torch.testing.assert_close(scripted(z, v, a), eager, rtol=0, atol=1e-12)
    path = tmp_path / "custom.pt"
    torch.jit.save(scripted, str(path))
    loaded = torch.jit.load(str(path))
    torch.testing.assert_close(loaded(z, v, a), eager, rtol=0, atol=1e-12)


def test_linear_regressor_is_first_order_tsk_and_scripts():
    z, _, _, lower, upper = _inputs(12, (6,), 3, 2)
    for bias in (True, False):
        layer = _layer(3, 2, 2, 13, regressor="linear", bias=bias)
        assert layer.n_features == 3 + int(bias)
        torch.testing.assert_close(
            layer.regressor(z), linear_regressor(z, bias=bias), rtol=0, atol=0
        )
        out = layer(z, None, None, lower, upper)
        scripted = torch.jit.script(layer)
        torch.testing.assert_close(scripted(z, None, None, lower, upper).y, out.y, rtol=0, atol=0)


def test_float32_model_fits_and_predicts_like_float64():
    gen = torch.Generator().manual_seed(14)
    z, v, a = torch.randn(3, 400, 2, generator=gen, dtype=F64).unbind(0)
    y = torch.stack([z[:, 0] - 0.3 * v[:, 1], 0.5 * a[:, 0] + z[:, 1]], -1)
    centers = torch.randn(3, 2, generator=gen, dtype=F64)
    outputs = {}
    for dtype in (torch.float64, torch.float32):
        membership = GaussianIT2Membership(centers.to(dtype))
        layer = PolynomialOperatorLayer(2, 2, 3, reducer="soft", temperature=0.05, dtype=dtype)
        assert layer.type_reducer.raw_temperature.dtype == dtype
        zd, vd, ad, yd = (t.to(dtype) for t in (z, v, a, y))
        optimizer = RLSDFFOptimizer([layer.consequents], beta0=0.999, beta_star=0.0, delta=1e2)
        with torch.no_grad():
            lower, upper = membership(zd)
            optimizer.step(layer.regressor(zd, vd, ad), yd, normalized_firing(lower, upper))
            outputs[dtype] = layer(zd, vd, ad, lower, upper).y
    assert outputs[torch.float32].dtype == torch.float32
    # float32 rounding through 400 RLS steps: about 1e-6 here
    torch.testing.assert_close(
        outputs[torch.float32].double(), outputs[torch.float64], rtol=0, atol=1e-4
    )


@pytest.mark.parametrize("method", TYPE_REDUCTION_METHODS)
def test_layer_scripts_for_every_reducer(method):
    z, v, a, lower, upper = _inputs(9, (7,), 2, 3)
    layer = _layer(2, 2, 3, 10, reducer=method, temperature=0.1 if method == "soft" else None)
    scripted = torch.jit.script(layer)
    for got, want in zip(
        scripted(z, v, a, lower, upper), layer(z, v, a, lower, upper), strict=True
    ):
        torch.testing.assert_close(got, want, rtol=0, atol=1e-12)
    torch.testing.assert_close(scripted.regressor(z, v, a), layer.regressor(z, v, a))


@pytest.fixture(scope="module")
def gp_model():
    data = make_coupled_limb_benchmark(n_episodes=3, samples_per_episode=300, seed=2)
    train, test = data.split(test_episodes=[2])
    # the paper's unbounded consequents: no input or output saturation outside the blocks
    config = GPIT2PFLConfig.paper(n_rules=5, gp_observations=48, gp_iterations=10)
    return GPIT2PFL(config).fit(train.x, train.y, DT, train.episode_index), train, test


def test_the_public_blocks_rebuild_gp_it2pfl(gp_model):
    """FCM weights + RLSDFFOptimizer reproduce the fitted consequents; the layer with the GP
    membership reproduces predict()."""
    model, train, test = gp_model
    cfg = model.config
    layer = PolynomialOperatorLayer(
        model.n_inputs,
        model.n_outputs,
        model.n_rules,
        degree=cfg.degree,
        bias=cfg.bias,
        terms=cfg.terms,
        reducer=cfg.type_reducer,
    )
    kin = model.features(train.x, DT, train.episode_index)
    regressors = layer.regressor(kin.position, kin.velocity, kin.acceleration)
    torch.testing.assert_close(regressors, model.regressor(kin), rtol=0, atol=0)
    fcm = FCMMembership(model.membership.centers, float(model.membership.chi.detach()))
    weights, _ = fcm(kin.position)
    targets = (torch.as_tensor(train.y, dtype=F64) - model.output_mean) / model.output_std
    rls = model.rls
    optimizer = RLSDFFOptimizer(
        [layer.consequents],
        beta0=rls.beta0.detach(),
        beta_star=rls.beta_star.detach(),
        delta=rls.delta.detach(),
        max_trace_ratio=rls.max_trace_ratio,
        least_squares=rls.least_squares,
    )
    optimizer.step(regressors, targets, weights)
    torch.testing.assert_close(layer.consequents.data, model.consequents(), rtol=0, atol=1e-9)

    pred = model.predict(test.x, DT, test.episode_index, details=True)
    kin = model.features(test.x, DT, test.episode_index)
    with torch.no_grad():
        lower, upper = model.membership(kin.position)
        out = layer(kin.position, kin.velocity, kin.acceleration, lower, upper)
    y = out.y * model.output_std + model.output_mean
    torch.testing.assert_close(y, pred.y, rtol=0, atol=1e-9)


@pytest.mark.parametrize(
    "overrides",
    [
        {"membership": "type1"},  # type1_pfl
        {"terms": ("zz",), "bias": False},  # it2pfl_no_cross, without the bias
        {"regressor": "linear", "membership": "type1"},  # linear_tsk
        {"rls_mode": "global", "membership": "type1"},
    ],
    ids=["type1", "no_cross", "linear", "global"],
)
def test_the_blocks_rebuild_the_ablations(overrides):
    data = make_coupled_limb_benchmark(n_episodes=3, samples_per_episode=250, seed=3)
    train, test = data.split(test_episodes=[2])
    config = GPIT2PFLConfig.paper(n_rules=3, gp_observations=32, gp_iterations=5, **overrides)
    model = GPIT2PFL(config).fit(train.x, train.y, DT, train.episode_index)
    layer = PolynomialOperatorLayer(
        model.n_inputs,
        model.n_outputs,
        model.n_rules,
        degree=config.degree,
        bias=config.bias,
        terms=config.terms,
        regressor=config.regressor,
        reducer=config.type_reducer,
    )
    fcm = FCMMembership(model.membership.centers, config.chi)
    kin = model.features(train.x, DT, train.episode_index)
    weights, _ = fcm(kin.position)
    targets = (torch.as_tensor(train.y, dtype=F64) - model.output_mean) / model.output_std
    rls = model.rls
    optimizer = RLSDFFOptimizer(
        [layer.consequents],
        beta0=rls.beta0.detach(),
        beta_star=rls.beta_star.detach(),
        delta=rls.delta.detach(),
        max_trace_ratio=rls.max_trace_ratio,
        mode=config.rls_mode,
        least_squares=rls.least_squares,
    )
    optimizer.step(layer.regressor(*kin), targets, weights)
    torch.testing.assert_close(layer.consequents.data, model.consequents(), rtol=0, atol=1e-9)

    pred = model.predict(test.x, DT, test.episode_index, details=True)
    kin = model.features(test.x, DT, test.episode_index)
    membership = fcm if config.membership == "type1" else model.membership
    with torch.no_grad():
        out = layer(*kin, *membership(kin.position))
    y = out.y * model.output_std + model.output_mean
    torch.testing.assert_close(y, pred.y, rtol=0, atol=1e-9)


def test_bad_input_raises_clear_errors():
    z, v, a, lower, upper = _inputs(11, (5,), 2, 3)
    layer = PolynomialOperatorLayer(2, 1, 3)
    with pytest.raises(ValueError, match="v is None"):
        layer(z, None, a, lower, upper)
    with pytest.raises(ValueError, match="z must have shape"):
        layer(z[:, :1], v[:, :1], a[:, :1], lower, upper)
    with pytest.raises(ValueError, match="lower must have shape"):
        layer(z, v, a, lower[:, :2], upper)
    with pytest.raises(ValueError, match="dtype"):
        layer(z.float(), v.float(), a.float(), lower.float(), upper.float())
    with pytest.raises(ValueError, match="consequents must be"):
        layer(z, v, a, lower, upper, consequents=torch.zeros(3, 1, 5, dtype=F64))
    with pytest.raises(ValueError, match="w_lower"):
        layer(z, v, a, upper, lower)
    with pytest.raises(ValueError, match=r"regressors must be a torch.float64 tensor of shape"):
        layer.rule_outputs(torch.zeros(5, 4, dtype=F64))
    with pytest.raises(ValueError, match="z contains NaN"):
        layer.regressor(z * float("nan"), v, a)
    with pytest.raises(ValueError, match="unknown regressor 'cubic'; valid regressors"):
        PolynomialOperatorLayer(2, 1, 3, regressor="cubic")
    with pytest.raises(ValueError, match="unknown type-reduction method"):
        PolynomialOperatorLayer(2, 1, 3, reducer="centroid")
    with pytest.raises(ValueError, match="temperature"):
        PolynomialOperatorLayer(2, 1, 3, reducer="soft")
    with pytest.raises(ValueError, match="n_rules"):
        PolynomialOperatorLayer(2, 1, 0)
    with pytest.raises(ValueError, match="degree"):
        PolynomialOperatorLayer(2, 1, 3, degree=0)


def test_readme_block_table_names_public_exports():
    """Every block the README's "Building your own model" table lists is in its package's
    ``__all__``, and every class and function added there for building models is listed."""
    import importlib
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## Building your own model", 1)[1].split("\n## ", 1)[0]
    listed = re.findall(r"^\| `(\w+)\.(\w+)` \|", section, flags=re.MULTILINE)
    assert len(listed) == 7
    for package, name in listed:
        module = importlib.import_module(f"torch_it2pf.{package}")
        assert name in module.__all__, f"{package}.{name} is not exported"
    blocks = {
        ("membership", "GaussianIT2Membership"),
        ("membership", "FCMMembership"),
        ("membership", "MembershipLayer"),
        ("membership", "normalized_firing"),
        ("polynomial", "PolynomialOperatorLayer"),
        ("optim", "RLSDFFOptimizer"),
    }
    assert blocks <= set(listed)
