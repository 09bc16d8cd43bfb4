"""The design groups of broad-design training: ``wide`` (what the wide recipe trains, validates and selects on)
and ``fourleg-unseen`` (where its zero-shot transfer is measured), kept apart."""

import itertools

from modbot.design.design import Design
from modbot.design.library import groups, resolve, shipped
from modbot.design.stability import check_design

# The list, verbatim: every six-module design except the four-leg/two-wheel family (of which only the
# paper's three training designs are in) and two five-leg designs, plus four with empty ports.
WIDE = """llllll llllwl lllwll lllwww llwlll llwlww llwwll llwwlw llwwwl llwwww lwllll lwllwl lwllww lwlwlw lwlwwl
lwlwww lwwllw lwwlwl lwwlww lwwwll lwwwlw lwwwwl lwwwww wllllw wlllww wllwlw wllwwl wllwww wlwllw wlwlwl wlwlww
wlwwll wlwwlw wlwwwl wlwwww wwlllw wwllwl wwllww wwlwll wwlwlw wwlwwl wwlwww wwwlll wwwllw wwwlwl wwwlww wwwwll
wwwwlw wwwwwl wwwwww lnwwnl nlllll lllnll lnllll""".split()
FOURLEG = sorted({"".join(p) for p in itertools.permutations("llllww")})


def test_wide_group_is_the_listed_designs_each_shipped_and_accepted_by_the_stability_check():
    assert len(WIDE) == len(set(WIDE)) == 54
    assert groups()["wide"] == WIDE
    files = shipped()
    for name in WIDE:
        assert name in files, name
        [design] = resolve(name)
        assert design.to_string() == name and design.description
        assert check_design(design).accepted, name


def test_wide_holds_every_six_module_design_but_the_held_out_ones():
    six = {"".join(p) for p in itertools.product("lw", repeat=6)}
    train = set(groups()["train"])
    left_out = six - set(WIDE)
    # the four-leg/two-wheel family but its three training designs, and two five-leg designs
    assert set(FOURLEG) - train <= left_out
    assert sorted(left_out - set(FOURLEG)) == ["lllllw", "wlllll"]
    assert train <= set(WIDE)


def test_fourleg_unseen_is_the_four_leg_two_wheel_family_outside_training_and_disjoint_from_wide():
    unseen = groups()["fourleg-unseen"]
    assert len(FOURLEG) == 15
    assert sorted(unseen) == sorted(set(FOURLEG) - set(groups()["train"]))
    assert len(unseen) == 12
    assert not set(unseen) & set(WIDE)
    assert set(groups()["test"]) <= set(unseen)  # Table 1's held-out designs are part of it
    assert set(groups()["val"]) <= set(unseen)
    for name in unseen:
        assert Design.from_string(name).to_string() == name and name in shipped()
