"""The recipe: one validated budget that names a bad value."""

from dataclasses import dataclass

import pytest

from course_il.recipe import FAST, FULL, Recipe, profile


def test_profiles_and_fast_mode(monkeypatch):
    monkeypatch.setenv("COURSE_IL_FAST", "1")
    assert profile() is FAST and profile(False) is FULL
    monkeypatch.setenv("COURSE_IL_FAST", "0")
    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    assert profile() is FULL and profile(True) is FAST
    assert len(FULL.train_seeds) >= 5  # every claim is measured over at least five training seeds
    assert FAST.n_demos < FULL.n_demos and FAST.n_steps < FULL.n_steps


@pytest.mark.parametrize("field, value, says", [
    ("n_demos", 0, "n_demos must be an integer >= 1, got 0"),
    ("n_steps", 2.5, "n_steps must be an integer >= 1, got 2.5"),
    ("batch_size", True, "batch_size must be an integer >= 1, got True"),
    ("lr", -1e-3, "lr must be a finite number > 0"),
    ("lr", float("nan"), "lr must be a finite number > 0"),
    ("depth", -1, "depth must be an integer >= 0"),
    ("train_seeds", (), "train_seeds must be a non-empty tuple"),
    ("train_seeds", (1, 1), "without repeats"),
    ("train_seeds", (0, -2), "train_seeds must be a non-empty tuple of integers >= 0"),
    ("name", "", "name must be a non-empty string"),
])
def test_a_bad_value_is_named(field, value, says):
    with pytest.raises(ValueError) as exc:
        FULL.replace(**{field: value})
    assert says in str(exc.value) and f"Recipe.{field}" in str(exc.value)


def test_replace_rejects_unknown_fields_and_lists_become_tuples():
    with pytest.raises(ValueError, match="has no field n_demo; its fields: "):
        FULL.replace(n_demo=3)
    r = FULL.replace(train_seeds=[10, 11])
    assert r.train_seeds == (10, 11) and FULL.train_seeds == (0, 1, 2, 3, 4)
    assert FULL.with_seeds(None) is FULL and FULL.with_seeds([7]).train_seeds == (7,)
    assert "100 demos, 3000 Adam steps" in FULL.describe()


def test_a_head_adds_its_own_fields():
    @dataclass(frozen=True)
    class HeadRecipe(Recipe):
        n_components: int = 5
        POSITIVE_INTS = ("n_components",)

    r = HeadRecipe.from_recipe(FAST, n_components=2)
    assert (r.n_demos, r.n_components, r.name) == (FAST.n_demos, 2, "fast")
    with pytest.raises(ValueError, match="HeadRecipe.n_components must be an integer >= 1, got 0"):
        HeadRecipe.from_recipe(FAST, n_components=0)
    with pytest.raises(ValueError, match="has no field bins"):
        HeadRecipe.from_recipe(FAST, bins=3)


def test_three_profiles_by_name_flag_or_environment(monkeypatch):
    from course_il.policies.gmm import GMM_DEFAULT, GMM_FAST, GMM_FULL
    from course_il.recipe import DEFAULT, FAST, FULL, HEADS, PROFILES, profile, profile_name

    assert PROFILES == ("fast", "default", "full")
    assert (profile("fast"), profile("default"), profile("full")) == (FAST, DEFAULT, FULL)
    assert (profile("fast", "gmm"), profile("default", "gmm"), profile("full", "gmm")) == (GMM_FAST, GMM_DEFAULT, GMM_FULL)
    for head in HEADS:  # one shape: every head has its three recipes, each named for its profile
        recipes = [profile(kind, head) for kind in PROFILES]
        assert all(isinstance(r, Recipe) for r in recipes) and len(recipes[1].train_seeds) >= 3, head
        assert len(recipes[2].train_seeds) >= 5 and recipes[1].train_seeds == (0, 1, 2), head
    with pytest.raises(ValueError, match="unknown head 'lstm': use one of bc, gmm, binned, diffusion, pusht, dagger"):
        profile("full", "lstm")
    assert profile(True) is FAST and profile(False) is FULL  # the older fast flag
    assert len(DEFAULT.train_seeds) >= 3 and len(FULL.train_seeds) >= 5
    monkeypatch.delenv("COURSE_IL_FAST", raising=False)
    monkeypatch.delenv("NBGRADER_EXECUTION", raising=False)
    monkeypatch.delenv("COURSE_IL_PROFILE", raising=False)
    assert profile_name() == "full"  # a notebook's own run
    monkeypatch.setenv("COURSE_IL_FAST", "1")
    assert profile_name() == "fast"
    monkeypatch.setenv("COURSE_IL_PROFILE", "default")
    assert profile_name() == "default" and profile(head="gmm") is GMM_DEFAULT
    monkeypatch.setenv("COURSE_IL_PROFILE", "quick")
    with pytest.raises(ValueError, match="COURSE_IL_PROFILE='quick' is not a profile: use one of fast, default, full"):
        profile()
    with pytest.raises(ValueError, match="unknown profile 'medium'"):
        profile("medium")


def test_a_pusht_recipe_names_its_heads_and_keeps_the_claims_head_on_every_seed():
    from course_il.policies.chunked import PUSHT_DEFAULT, PUSHT_FULL

    assert PUSHT_FULL.heads == PUSHT_FULL.HEADS and PUSHT_DEFAULT.first_seed_only == ("MSE", "GMM")
    assert PUSHT_FULL.CLAIM_HEAD == "diffusion, chunks" and PUSHT_FULL.CLAIM_HEAD in PUSHT_DEFAULT.heads
    with pytest.raises(ValueError, match="heads"):
        PUSHT_FULL.replace(heads=("MSE", "GMM", "diffusion"))
    with pytest.raises(ValueError, match="heads"):
        PUSHT_FULL.replace(first_seed_only=("diffusion, chunks",))
    with pytest.raises(ValueError, match="first_seed_only"):
        PUSHT_FULL.replace(first_seed_only=("LSTM",))
