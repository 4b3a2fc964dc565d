"""``footstep_studies.study_table``: episode-by-episode comparison of study rows."""

import json
from pathlib import Path

import pytest

from footstep_studies import study_table as st


def _row(done: dict[int, bool], **setting) -> dict:
    eps = [{"profile": "flat", "seed": 0, "L": 0.2, "pushes": None, "completed": True}]
    eps += [
        {"profile": "II", "seed": s, "L": None, "pushes": "random:2:25:100", "completed": c}
        for s, c in done.items()
    ]
    return {**setting, "episodes_detail": eps}


def test_won_lost_and_the_exact_sign_test() -> None:
    ref = _row({s: s < 1005 for s in range(1000, 1020)}, z_tube=0.0)
    # wins 1005-1010 (6), loses 1000 (1): p = 2 * P(X <= 1 | n = 7) = 2 * 8 / 128
    row = _row({s: 1001 <= s <= 1010 for s in range(1000, 1020)}, z_tube=1.0)
    c = st.paired(ref, row)
    assert c["completed"] == 11 and c["pushed_completed"] == 10 and c["episodes"] == 21
    assert [k[1] for k in c["won"]] == list(range(1005, 1011))
    assert [k[1] for k in c["lost"]] == [1000]
    assert c["p"] == pytest.approx(16 / 128)
    same = st.paired(ref, ref)
    assert same["won"] == same["lost"] == [] and same["p"] == 1.0


def test_different_episode_sets_are_refused() -> None:
    with pytest.raises(ValueError, match="different episodes"):
        st.paired(_row({1000: True}), _row({1001: True}))


def test_table_names_settings_and_reference(tmp_path: Path) -> None:
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps([_row({1000: False, 1001: True}, z_tube=0.0)]))
    b.write_text(json.dumps([_row({1000: True, 1001: True}, z_tube=2.0)]))
    text = st.table([a, b])
    assert "reference: z_tube 0.0" in text
    assert "| as the reference | 2/3 | 1 | - | - | 1.00 |" in text
    assert "| z_tube 2.0 | 3/3 | 2 | II 1000 pushed | - | 1.00 |" in text
    with pytest.raises(ValueError, match="no such row"):
        st.table([a, b], ref_index=3)


def test_a_field_the_reference_predates_counts_at_its_old_value() -> None:
    ref = _row({1000: True}, swing_w=100.0)  # written before "arms" existed
    same = _row({1000: True}, swing_w=100.0, arms="fixed", angmom_w=0.0)
    armed = _row({1000: True}, swing_w=100.0, arms="actuated", angmom_w=0.3)
    assert st.setting_of(same, ref) == "as the reference"
    assert st.setting_of(armed, ref) == "angmom_w 0.3, arms actuated"
