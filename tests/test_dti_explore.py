"""The explore step's second wave (pyclrender.animation.explore.second_wave): it goes where
the first wave's rows are least like the interpolation of their neighbours, keeps the first
wave's rows, and spends exactly the rest of the budget."""
import numpy as np

from pyclrender.animation.explore import morton2, second_wave
from pyclrender.animation.samples import VIEW_DTYPE
from pyclrender.animation.storage import DTIStore

W, H, N = 32, 16, 256


def frame_views():
    views = np.zeros(W * H, VIEW_DTYPE)
    y, x = np.divmod(np.arange(W * H), W)
    views["position"] = np.stack([x / W, y / W, np.zeros(W * H)], axis=1)
    views["normal"] = (0, 0, 1)
    return views


def test_the_second_wave_goes_where_rows_vary(tmp_path, rng):
    store = DTIStore.create_or_resume(tmp_path / "a.dti", {"test": 1})
    views = {0: frame_views()}
    wave1 = {0: np.arange(0, W * H, 5).astype(np.int32)}
    x = wave1[0] % W
    # left half: every row the same (interpolation is exact); right half: rows unlike each other
    V = np.ones((len(x), N), np.uint8)
    right = x >= W // 2
    V[right] = rng.uniform(size=(right.sum(), N)) < 0.5
    store.save_npz("wave1_00000.npz", rows=wave1[0], V=np.packbits(V.astype(bool), axis=1),
                   rays=np.int64(V.size))
    order = np.argsort(morton2(W, H), kind="stable")
    store.save("explore_scores.npy", np.ones(W * H, np.float32))
    extra = 60
    plan = second_wave(store, [0], views, wave1, order, diag=1.0, pixel=1.0 / W,
                        budget=len(wave1[0]) + extra, seed=0, N=N)
    rows = plan[0]
    assert np.all(np.diff(rows) > 0) and set(wave1[0]) <= set(rows)
    new = np.setdiff1d(rows, wave1[0])
    assert len(new) == extra
    assert np.mean(new % W >= W // 2 - 1) > 0.9          # the variation's half (and its edge)
    # nothing more to spend: the first wave alone
    same = second_wave(store, [0], views, wave1, order, 1.0, 1.0 / W, len(wave1[0]), 0, N)
    np.testing.assert_array_equal(same[0], wave1[0])
