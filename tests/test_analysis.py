import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from sb3_meta.common.maml.analysis import (
    canonical_correlations,
    cca_similarity,
    layer_activations,
    linear_cka,
    plot_representation_change,
    representation_change,
)

torch.set_num_threads(1)


def random_orthogonal(d, rng):
    q, r = np.linalg.qr(rng.standard_normal((d, d)))
    return q * np.sign(np.diag(r))


def naive_linear_cka(x, y):
    """CKA from its definition: normalised HSIC of the linear Gram matrices with an explicit centering matrix."""
    n = x.shape[0]
    h = np.eye(n) - np.ones((n, n)) / n

    def hsic(k, l_):
        return np.trace(k @ h @ l_ @ h) / (n - 1) ** 2

    k, l_ = x @ x.T, y @ y.T
    return hsic(k, l_) / np.sqrt(hsic(k, k) * hsic(l_, l_))


@pytest.fixture
def rng():
    return np.random.default_rng(0)


@pytest.fixture
def correlated(rng):
    """``x`` (200, 6) and ``y``: a noisy nonlinear-ish mix of ``x`` with more units."""
    x = rng.standard_normal((200, 6))
    y = np.tanh(x @ rng.standard_normal((6, 8))) + 0.3 * rng.standard_normal((200, 8))
    return x, y


def test_self_similarity_is_one(rng):
    x = rng.standard_normal((100, 7)) * rng.uniform(0.01, 10.0, size=7) + 5.0
    assert linear_cka(x, x) == pytest.approx(1.0, abs=1e-12)
    assert cca_similarity(x, x) == pytest.approx(1.0, abs=1e-12)
    assert cca_similarity(x, x, keep_variance=None) == pytest.approx(1.0, abs=1e-12)
    assert cca_similarity(torch.as_tensor(x, dtype=torch.float32), x) == pytest.approx(1.0, abs=1e-6)


def test_cka_matches_naive_hsic_formula(rng, correlated):
    x, y = correlated
    x, y = x[:30], y[:30, :5]
    assert linear_cka(x, y) == pytest.approx(naive_linear_cka(x, y), rel=1e-10)
    z = rng.standard_normal((30, 3)) + 2.0
    assert linear_cka(x, z) == pytest.approx(naive_linear_cka(x, z), rel=1e-10)


def test_cka_invariances(rng, correlated):
    x, y = correlated
    reference = linear_cka(x, y)
    assert 0.0 < reference < 1.0
    q = random_orthogonal(x.shape[1], rng)
    assert linear_cka(x @ q, y) == pytest.approx(reference, rel=1e-10)
    assert linear_cka(x, 3.7 * y @ random_orthogonal(y.shape[1], rng)) == pytest.approx(reference, rel=1e-10)
    assert linear_cka(x + 4.0, y - 1.0) == pytest.approx(reference, rel=1e-10)
    assert linear_cka(y, x) == pytest.approx(reference, rel=1e-12)
    # ... but not to general invertible linear maps (that is what distinguishes it from CCA).
    a = rng.standard_normal((x.shape[1], x.shape[1])) @ np.diag([1, 1, 1, 1, 1, 30.0])
    assert linear_cka(x @ a, y) != pytest.approx(reference, rel=1e-3)


def test_cca_invariant_to_invertible_linear_maps(rng, correlated):
    x, y = correlated
    reference = cca_similarity(x, y, keep_variance=None)
    assert 0.0 < reference < 1.0
    a = rng.standard_normal((6, 6)) + 3.0 * np.eye(6)
    b = rng.standard_normal((8, 8)) + 3.0 * np.eye(8)
    assert cca_similarity(x @ a + 2.0, y @ b, keep_variance=None) == pytest.approx(reference, rel=1e-8)
    assert cca_similarity(y, x, keep_variance=None) == pytest.approx(reference, rel=1e-10)
    # With the default SVD reduction it stays invariant to rotations and isotropic scaling.
    default = cca_similarity(x, y)
    assert cca_similarity(0.01 * x @ random_orthogonal(6, rng), y) == pytest.approx(default, rel=1e-8)


def test_cca_matches_covariance_formula(rng, correlated):
    """The SVD route agrees with the textbook eigen-decomposition of Sxx^-1 Sxy Syy^-1 Syx."""
    x, y = correlated
    xc, yc = x - x.mean(0), y - y.mean(0)
    sxx, syy, sxy = xc.T @ xc, yc.T @ yc, xc.T @ yc
    eig = np.linalg.eigvals(np.linalg.solve(sxx, sxy) @ np.linalg.solve(syy, sxy.T))
    expected = np.sort(np.sqrt(np.clip(eig.real, 0, None)))[::-1]
    got = canonical_correlations(x, y, keep_variance=None).numpy()
    np.testing.assert_allclose(got, expected, atol=1e-10)


def test_independent_lower_than_correlated(rng, correlated):
    x, y = correlated
    independent = rng.standard_normal((200, 8))
    for measure in (linear_cka, cca_similarity):
        assert measure(x, y) > measure(x, independent) + 0.3
    assert cca_similarity(x, independent) < 0.25
    assert linear_cka(x, independent) < 0.15


def test_rank_deficient_and_constant_inputs(rng):
    x = rng.standard_normal((50, 4))
    duplicated = np.concatenate([x, x @ rng.standard_normal((4, 6))], axis=1)  # rank 4 in 10 columns
    assert cca_similarity(x, duplicated) == pytest.approx(1.0, abs=1e-9)
    assert cca_similarity(x, duplicated, keep_variance=None) == pytest.approx(1.0, abs=1e-9)
    constant = np.full((50, 3), 0.1)
    for measure in (linear_cka, cca_similarity):
        assert measure(x, constant) == 0.0
        assert measure(constant, constant) == 0.0
        assert measure(np.zeros((50, 2)), x) == 0.0
    assert canonical_correlations(x, constant).numel() == 0
    assert cca_similarity(x, 2.0 * x, n_components=2) == pytest.approx(1.0, abs=1e-9)
    assert canonical_correlations(x, duplicated, n_components=2).numel() == 2
    assert canonical_correlations(x, duplicated, n_components=20).numel() == 4
    with pytest.raises(ValueError, match="same inputs"):
        linear_cka(x, x[:10])
    with pytest.raises(ValueError, match="keep_variance"):
        cca_similarity(x, x, keep_variance=1.5)
    with pytest.raises(ValueError, match="NaN"):
        cca_similarity(x, np.full((50, 2), np.nan))


@pytest.fixture(scope="module")
def pendulum_policy():
    model = PPO(
        "MlpPolicy", "Pendulum-v1", n_steps=16, batch_size=16, policy_kwargs={"net_arch": [16, 16]}, device="cpu", seed=0
    )
    return model.policy


def observations(policy, n=300, seed=0):
    space = policy.observation_space
    space.seed(seed)
    return np.stack([space.sample() for _ in range(n)])


def snapshot(policy):
    return {name: p.detach().clone() for name, p in policy.named_parameters()}


def assert_unchanged(policy, before):
    after = dict(policy.named_parameters())
    assert after.keys() == before.keys()
    for name, value in before.items():
        assert torch.equal(after[name], value), name


def test_layer_activations_pendulum(pendulum_policy):
    policy = pendulum_policy
    obs = observations(policy)
    original = snapshot(policy)
    acts = layer_activations(policy, obs)
    assert list(acts) == ["features", "policy_net.0", "policy_net.1", "action_net"]
    assert [tuple(a.shape) for a in acts.values()] == [(300, 3), (300, 16), (300, 16), (300, 1)]
    obs_tensor = torch.as_tensor(obs)
    torch.testing.assert_close(acts["features"], obs_tensor)
    with torch.no_grad():
        mean = policy.get_distribution(obs_tensor).distribution.mean
    torch.testing.assert_close(acts["action_net"], mean)
    assert acts["policy_net.1"].abs().max() <= 1.0  # after the Tanh
    # Tensors and single observations work too.
    torch.testing.assert_close(layer_activations(policy, obs_tensor)["action_net"], mean)
    assert layer_activations(policy, obs[0])["action_net"].shape == (1, 1)
    with pytest.raises(KeyError, match="Unknown parameter"):
        layer_activations(policy, obs, {"action_net.weights": torch.zeros(1, 16)})
    assert_unchanged(policy, original)


def test_params_override_matches_a_modified_copy(pendulum_policy):
    policy = pendulum_policy
    obs = torch.as_tensor(observations(policy, n=20))
    params = {name: p.detach() + 0.1 * torch.randn_like(p) for name, p in policy.named_parameters()}
    acts = layer_activations(policy, obs, params)
    w0, b0 = params["mlp_extractor.policy_net.0.weight"], params["mlp_extractor.policy_net.0.bias"]
    w1, b1 = params["mlp_extractor.policy_net.2.weight"], params["mlp_extractor.policy_net.2.bias"]
    h0 = torch.tanh(obs @ w0.T + b0)
    h1 = torch.tanh(h0 @ w1.T + b1)
    torch.testing.assert_close(acts["policy_net.0"], h0)
    torch.testing.assert_close(acts["policy_net.1"], h1)
    torch.testing.assert_close(acts["action_net"], h1 @ params["action_net.weight"].T + params["action_net.bias"])


def test_representation_change_own_params_and_anil_perturbation(pendulum_policy):
    policy = pendulum_policy
    obs = observations(policy)
    original = snapshot(policy)
    own = {name: p.detach().clone() for name, p in policy.named_parameters()}
    same = representation_change(policy, obs, None, own)
    assert list(same) == ["features", "policy_net.0", "policy_net.1", "action_net"]
    for values in same.values():
        assert values == {"cca": pytest.approx(1.0), "cka": pytest.approx(1.0)}
    # The measures themselves (not only the identical-activations shortcut) give 1 on real layers.
    acts = layer_activations(policy, obs)
    for act in acts.values():
        assert cca_similarity(act, act) == pytest.approx(1.0, abs=1e-6)
        assert linear_cka(act, act) == pytest.approx(1.0, abs=1e-6)

    generator = torch.Generator().manual_seed(1)
    head = {
        name: p.detach() + torch.randn(p.shape, generator=generator)
        for name, p in policy.named_parameters()
        if name.startswith("action_net.")
    }
    anil = representation_change(policy, obs, None, head)
    for layer in ("features", "policy_net.0", "policy_net.1"):
        assert anil[layer] == {"cca": 1.0, "cka": 1.0}
    assert anil["action_net"]["cca"] < 0.99
    assert anil["action_net"]["cka"] < 0.99

    # A MAML-style change of the first hidden layer changes everything downstream of it.
    body = {"mlp_extractor.policy_net.0.weight": policy.mlp_extractor.policy_net[0].weight.detach() * -2.0 + 0.5}
    maml = representation_change(policy, obs, head, body)
    assert maml["features"]["cca"] == 1.0
    assert maml["policy_net.0"]["cka"] < 0.99
    assert maml["policy_net.1"]["cka"] < 0.99
    assert_unchanged(policy, original)


def test_discrete_actions_cartpole():
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=16, batch_size=16, policy_kwargs={"net_arch": [8]}, device="cpu", seed=0)
    policy = model.policy
    obs = observations(policy, n=200)
    original = snapshot(policy)
    acts = layer_activations(policy, obs)
    assert list(acts) == ["features", "policy_net.0", "action_net"]
    assert tuple(acts["action_net"].shape) == (200, 2)
    with torch.no_grad():
        probs = policy.get_distribution(torch.as_tensor(obs)).distribution.probs
    torch.testing.assert_close(torch.softmax(acts["action_net"], dim=-1), probs)
    head = {name: p.detach() * 3.0 + 0.5 for name, p in policy.named_parameters() if name.startswith("action_net.")}
    results = representation_change(policy, obs, None, head)
    assert results["policy_net.0"] == {"cca": 1.0, "cka": 1.0}
    assert 0.0 <= results["action_net"]["cka"] <= 1.0
    assert_unchanged(policy, original)


def test_plot_representation_change():
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    results = {
        "features": {"cca": 1.0, "cka": 1.0},
        "policy_net.0": {"cca": 0.9, "cka": 0.8},
        "action_net": {"cca": 0.3, "cka": 0.2},
    }
    fig = plot_representation_change(results)
    ax = fig.axes[0]
    assert len(ax.patches) == 6
    assert [t.get_text() for t in ax.get_xticklabels()] == list(results)
    plt.close(fig)
    fig2, ax2 = plt.subplots()
    assert plot_representation_change(results, ax=ax2) is fig2
    plt.close(fig2)
