"""The gesture classifier: SCG against BFGS on a convex problem; GestureMLP accuracy, early
stopping, determinism, probabilities, persistence and input rules."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.optimize import minimize
from sklearn.base import clone

from pipeline.errors import UserError
from pipeline.models.mlp import GestureMLP
from pipeline.models.scg import SCG
from pipeline.models.torchutil import torch_settings

LABELS = np.array(["stop", "abort", "select", "attention", "validate", "init", "left", "right"])
D = 30


def gestures(spread: float, n_train: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """8 Gaussian classes in 30-d, means ``spread`` x N(0, 1) apart, unit noise: train and 40-per-class test."""
    rng = np.random.default_rng(seed)
    means = rng.normal(size=(len(LABELS), D)) * spread

    def draw(n: int) -> tuple[np.ndarray, np.ndarray]:
        c = np.repeat(np.arange(len(LABELS)), n)
        return means[c] + rng.normal(size=(len(c), D)), LABELS[c]

    return *draw(n_train), *draw(40)


@pytest.fixture(scope="module")
def separable():
    return gestures(1.0, 60, seed=0)


@pytest.fixture(scope="module")
def fitted(separable):
    x, y, _, _ = separable
    return GestureMLP().fit(x, y)


def test_scg_reaches_the_bfgs_minimum_of_a_convex_problem():
    """L2-regularised multinomial logistic regression, float64: the same minimum as BFGS."""
    rng = np.random.default_rng(0)
    n, d, k, reg = 300, 6, 4, 1e-2
    x = torch.from_numpy(rng.normal(size=(n, d)))
    y = torch.from_numpy((x.numpy() @ rng.normal(size=(d, k)) * 2 + rng.gumbel(size=(n, k))).argmax(axis=1))

    def objective(theta: torch.Tensor) -> torch.Tensor:
        logits = x @ theta[:d * k].reshape(d, k) + theta[d * k:]
        return torch.nn.functional.cross_entropy(logits, y) + 0.5 * reg * (theta ** 2).sum()

    def value_and_grad(t: np.ndarray) -> tuple[float, np.ndarray]:
        theta = torch.tensor(t, requires_grad=True)
        loss = objective(theta)
        loss.backward()
        return loss.item(), theta.grad.numpy()

    ref = minimize(value_and_grad, np.zeros(d * k + k), jac=True, method="BFGS", options={"gtol": 1e-10})

    theta = torch.zeros(d * k + k, dtype=torch.float64, requires_grad=True)
    opt = SCG([theta], tol=1e-8)

    def closure() -> torch.Tensor:
        opt.zero_grad()
        loss = objective(theta)
        loss.backward()
        return loss

    losses, before, theta_before = [], objective(theta).item(), theta.detach().clone()
    with torch_settings(1):
        for _ in range(500):
            loss = opt.step(closure)
            if opt.success:
                assert loss <= before  # step 7: a step is taken only when it reduces E
            else:
                assert loss == before and torch.equal(theta.detach(), theta_before)
            losses.append(loss)
            before, theta_before = loss, theta.detach().clone()
            if opt.converged:
                break
    assert opt.converged and len(losses) < 200
    # The README's figures (seed 0: loss 3.4e-16 apart relative, weights 5.6e-8), with a margin of 2-3x.
    assert abs(losses[-1] - ref.fun) <= 1e-15 * ref.fun
    np.testing.assert_allclose(theta.detach().numpy(), ref.x, rtol=0, atol=1e-7)


@pytest.mark.parametrize("optimizer", ["scg", "adam"])
def test_separable_gestures_are_learned(separable, optimizer):
    x, y, x_test, y_test = separable
    model = GestureMLP(optimizer=optimizer, lr=1e-2, max_iter=300).fit(x, y)
    assert list(model.classes_) == sorted(LABELS)
    assert (model.predict(x_test) == y_test).mean() > 0.95
    assert 1 <= model.n_iter_ <= 300 and model.fit_seconds_ > 0
    assert len(model.history_["train"]) == len(model.history_["validation"]) == model.n_iter_ + 1


def test_the_same_seed_gives_the_same_curves_and_probabilities(separable):
    x, y, x_test, _ = separable
    rng_before, threads_before = torch.get_rng_state(), torch.get_num_threads()
    deterministic_before = torch.are_deterministic_algorithms_enabled()
    a, b = GestureMLP(max_iter=15).fit(x, y), GestureMLP(max_iter=15).fit(x, y)
    assert a.history_ == b.history_
    assert np.array_equal(a.predict_proba(x_test), b.predict_proba(x_test))
    assert GestureMLP(max_iter=15, seed=1).fit(x, y).history_ != a.history_
    assert torch.equal(torch.get_rng_state(), rng_before) and torch.get_num_threads() == threads_before
    assert torch.are_deterministic_algorithms_enabled() == deterministic_before


@pytest.mark.parametrize("optimizer", ["scg", "adam"])
def test_early_stopping_keeps_the_best_validation_weights(optimizer):
    x, y, x_test, _ = gestures(0.5, 20, seed=1)  # few, overlapping samples: the network overfits
    model = GestureMLP(optimizer=optimizer, lr=1e-2, patience=4).fit(x, y)
    validation = model.history_["validation"]
    assert model.n_iter_ - model.best_iter_ == 4 < model.n_iter_  # stopped by patience, not max_iter
    assert validation[model.best_iter_] == min(validation) < validation[-1]
    # the weights after best_iter_ iterations, whose validation loss is the last of its history
    at_best = clone(model).set_params(max_iter=model.best_iter_).fit(x, y)
    assert at_best.history_["validation"][-1] == min(validation)
    assert np.array_equal(at_best.predict_proba(x_test), model.predict_proba(x_test))


def test_probabilities_and_the_decision_rule(fitted, separable):
    x_test = separable[2]
    proba = fitted.predict_proba(x_test)
    assert proba.dtype == np.float64 and proba.shape == (len(x_test), len(LABELS))
    assert (proba >= 0).all()
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.array_equal(fitted.predict(x_test), fitted.classes_[proba.argmax(axis=1)])


def test_state_round_trip_through_a_file(fitted, separable, tmp_path):
    path = tmp_path / "sg.pt"
    torch.save(fitted.state_dict(), path)
    loaded = GestureMLP(hidden=(3,), optimizer="adam").load_state_dict(torch.load(path, weights_only=True))
    x_test = separable[2]
    assert np.array_equal(loaded.predict_proba(x_test), fitted.predict_proba(x_test))
    assert np.array_equal(loaded.classes_, fitted.classes_)
    assert loaded.get_params() == fitted.get_params()
    assert loaded.history_ == fitted.history_ and loaded.best_iter_ == fitted.best_iter_
    with pytest.raises(UserError, match="not a GestureMLP state"):
        GestureMLP().load_state_dict({"params": {}})


@pytest.mark.parametrize("case", ["length", "one class", "nan", "singleton class", "optimizer"])
def test_bad_training_input_is_a_user_error(separable, case):
    x, y = separable[0].copy(), separable[1]
    model = GestureMLP(max_iter=2)
    if case == "length":
        y = y[:-1]
    elif case == "one class":
        y = np.full(len(y), "stop")
    elif case == "nan":
        x[3, 7] = np.nan
    elif case == "singleton class":
        y = y.copy()
        y[0] = "wave"
    else:
        model.set_params(optimizer="sgd")
    with pytest.raises(UserError):
        model.fit(x, y)


def test_bad_prediction_input_is_a_user_error(fitted, separable):
    x_test = separable[2]
    with pytest.raises(UserError):
        fitted.predict(x_test[:, :-1])
    x_test = x_test.copy()
    x_test[0, 0] = np.inf
    with pytest.raises(UserError):
        fitted.predict_proba(x_test)
    with pytest.raises(RuntimeError):
        GestureMLP().predict(x_test)
