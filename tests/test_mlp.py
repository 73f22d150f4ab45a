"""A learned policy as plain arrays (vs_formation_env.mlp, train.export): the compiled forward pass
against hand-computed and torch values, the files it is stored in, and the shipped model's figures."""

import json
import math
import pathlib
import pickle

import numpy as np
import pytest

from vs_formation_env.mlp import MlpPolicy

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "models" / "residual_medium.zip"
SHIPPED_POLICY = str(ROOT / "models" / "residual_medium.policy")


def test_a_two_layer_network_by_hand():
    # h = tanh(W0 x + b0), a = clip(W1 h + b1, -1, 1)
    w0, b0 = np.array([[1.0, -2.0], [0.5, 0.0]]), np.array([0.1, -0.2])
    w1, b1 = np.array([[2.0, 1.0], [-3.0, 0.0]]), np.array([0.0, 0.5])
    net = MlpPolicy((w0, w1), (b0, b1), "tanh", -1.0, 1.0)
    x = np.array([[0.3, 0.1], [0.0, 0.0]])
    h = np.tanh(x @ w0.T + b0)
    expected = np.clip(h @ w1.T + b1, -1.0, 1.0)
    np.testing.assert_allclose(net.act(x), expected, rtol=1e-12, atol=1e-15)  # numpy sums in its own order
    assert net.act(x)[1].tolist() == [math.tanh(0.1) * 2.0 + math.tanh(-0.2), 0.5 - 3.0 * math.tanh(0.1)]
    relu = MlpPolicy((w0, w1), (b0, b1), "relu", -10.0, 10.0)
    np.testing.assert_allclose(relu.act(x), np.maximum(x @ w0.T + b0, 0.0) @ w1.T + b1, rtol=1e-12)


def test_the_batch_does_not_change_a_row():
    rng = np.random.default_rng(0)
    net = MlpPolicy((rng.normal(size=(16, 5)), rng.normal(size=(2, 16))), (rng.normal(size=16), rng.normal(size=2)))
    obs = rng.normal(size=(9000, 5))  # the parallel kernel from B = 8192 (or 64)
    assert np.array_equal(net.act(obs)[[0, 4321, 8999]], net.act(obs[[0, 4321, 8999]]))


def test_save_and_load_give_the_same_policy_and_run_no_code(tmp_path):
    rng = np.random.default_rng(1)
    net = MlpPolicy(
        (rng.normal(size=(8, 3)), rng.normal(size=(2, 8))), (rng.normal(size=8), np.zeros(2)), "relu", -2, 2, 7
    )
    npz, meta = net.save(str(tmp_path / "p"))
    back = MlpPolicy.load(npz)  # a path ending in .npz names the pair
    obs = rng.normal(size=(4, 3))
    assert np.array_equal(back.act(obs), net.act(obs)) and (back.activation, back.num_timesteps) == ("relu", 7)
    with np.load(npz, allow_pickle=False) as data:  # plain arrays only
        assert sorted(data.files) == ["bias_0", "bias_1", "weight_0", "weight_1"]
    assert pickle.loads(pickle.dumps(back)).act(obs).tolist() == net.act(obs).tolist()


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda m: m.update(format="other"), "not a policy of format"),
        (lambda m: m.update(layers=3), "not the arrays of a 3-layer policy"),
        (lambda m: m.update(activation="sigmoid"), "activation must be one of"),
        (lambda m: m.update(low=1.0, high=-1.0), "low < high"),
    ],
)
def test_a_damaged_policy_file_is_refused_with_its_name(tmp_path, change, message):
    net = MlpPolicy((np.eye(2),), (np.zeros(2),))
    _, meta = net.save(str(tmp_path / "p"))
    data = json.loads(pathlib.Path(meta).read_text())
    change(data)
    pathlib.Path(meta).write_text(json.dumps(data))
    with pytest.raises(ValueError, match=message) as exc:
        MlpPolicy.load(str(tmp_path / "p"))
    assert "p" in str(exc.value)


def test_bad_arrays_are_refused():
    with pytest.raises(ValueError, match="layer 1 takes 3 inputs but layer 0 gives 2"):
        MlpPolicy((np.eye(2), np.ones((2, 3))), (np.zeros(2), np.zeros(2)))
    with pytest.raises(ValueError, match="NaN or inf"):
        MlpPolicy((np.full((2, 2), np.nan),), (np.zeros(2),))
    with pytest.raises(ValueError, match=r"observations must be \(M, 2\)"):
        MlpPolicy((np.eye(2),), (np.zeros(2),)).act(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="deterministic"):
        MlpPolicy((np.eye(2),), (np.zeros(2),)).predict(np.zeros((1, 2)), deterministic=False)


def test_the_exported_shipped_model_is_the_torch_policy_to_1e_5():
    """The stored observations (tests/data/residual_medium_obs.npz, C1 on two medium test fields
    under the model's options) through SB3's deterministic predict and through the kernel."""
    pytest.importorskip("stable_baselines3")
    from train.export import from_sb3
    from train.policy import load_model

    obs = np.load(ROOT / "tests" / "data" / "residual_medium_obs.npz")["obs"]
    model = load_model(str(SHIPPED), device="cpu")
    torch_action, _ = model.predict(obs, deterministic=True)
    shipped = MlpPolicy.load(SHIPPED_POLICY)
    np.testing.assert_allclose(shipped.act(obs), torch_action, atol=1e-5, rtol=0)
    assert np.array_equal(from_sb3(model).act(obs), shipped.act(obs))  # the shipped files are this export
    assert shipped.num_timesteps == model.num_timesteps


@pytest.mark.slow
def test_the_shipped_model_s_figures_are_pinned_bit_for_bit(tmp_path):
    """``train.evaluate`` runs the exported policy (float64, fixed order): the same numbers on any
    x86-64 machine with this numba and C library; these are the README's runs 1000000-1000001."""
    from train.evaluate import main as evaluate_main

    out = tmp_path / "ev"
    argv = ["--model", str(SHIPPED), "--out", str(out), "--seeds", "1000000-1000001", "--no-figures", "--quiet"]
    assert evaluate_main(argv) == 0
    runs = {
        r["seed"]: r["metrics"]
        for r in json.loads((out / "results.json").read_text())["runs"]
        if r["policy"] == "model"
    }
    assert runs[1000000]["f_obj_integral"] == 321.35133381404916
    assert runs[1000001]["f_obj_integral"] == 34.32858742533366
    assert runs[1000001]["completion_time"] == 54.1399999999978
    assert runs[1000000]["return"] == -268.8708536396784 and runs[1000000]["collisions"] == 0


ESCAPE = ROOT / "models" / "residual_escape_medium.zip"


def test_the_exported_escape_model_is_its_torch_policy_to_1e_5():
    """The residual over c1_escape ships exported too (the same observation size as the other)."""
    from train.export import from_sb3
    from train.policy import load_model

    obs = np.load(ROOT / "tests" / "data" / "residual_medium_obs.npz")["obs"]
    model = load_model(str(ESCAPE), device="cpu")
    torch_action, _ = model.predict(obs, deterministic=True)
    shipped = MlpPolicy.load(str(ROOT / "models" / "residual_escape_medium.policy"))
    np.testing.assert_allclose(shipped.act(obs), torch_action, atol=1e-5, rtol=0)
    assert np.array_equal(from_sb3(model).act(obs), shipped.act(obs))


@pytest.mark.slow
def test_the_escape_model_s_figures_are_pinned_bit_for_bit(tmp_path):
    """The docs' runs 1000000-1000001 of ``models/residual_escape_medium.zip`` through the exported
    kernel, over its base c1_escape (read from its config), with their trajectory hashes."""
    from train.evaluate import main as evaluate_main

    out = tmp_path / "ev"
    argv = ["--model", str(ESCAPE), "--out", str(out), "--seeds", "1000000-1000001", "--no-figures", "--quiet"]
    assert evaluate_main(argv) == 0
    results = json.loads((out / "results.json").read_text())
    runs = {r["seed"]: r["metrics"] for r in results["runs"] if r["policy"] == "model"}
    assert runs[1000000]["f_obj_integral"] == 19.42107263345384
    assert runs[1000001]["f_obj_integral"] == 28.405456810211472
    assert runs[1000001]["completion_time"] == 54.46999999999773
    assert runs[1000000]["return"] == 14.510369536847463 and runs[1000000]["collisions"] == 0
    assert runs[1000000]["trajectory_hash"] == "dcf63b6dc656e9139c9b060e1fd0ceb8"
    assert runs[1000001]["trajectory_hash"] == "6529a0ecba332d52e08d91df488eba6e"
    assert {r["policy"] for r in results["runs"]} == {"c1", "c2", "c1_escape", "model"}
