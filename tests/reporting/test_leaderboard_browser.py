"""The leaderboard page in a real browser: headless Chromium driven by selenium.

Needs the Debian packages ``chromium`` and ``chromium-driver`` and selenium (the ``dev`` extra); skipped with the
reason when one is missing (``.ci/run`` installs them).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.reporting.fake_submissions import SPECIAL_NAME

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
DRIVER = shutil.which("chromedriver")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install -e '.[dev]')")
    if CHROMIUM is None or DRIVER is None:
        pytest.skip("headless Chromium is not installed (apt-get install chromium chromium-driver)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--no-first-run",
                "--disable-dev-shm-usage", "--window-size=1400,1000"):
        opts.add_argument(arg)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
    try:
        driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    except Exception as exc:  # a browser that cannot start here is an environment problem, not a page bug
        pytest.skip(f"headless Chromium did not start: {type(exc).__name__}: {str(exc).splitlines()[0]}")
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture(scope="module")
def page(browser: Any, lb_built: tuple[Any, Path]) -> tuple[Any, dict[str, Any]]:
    board, site = lb_built
    browser.get((site / "index.html").resolve().as_uri())
    return browser, board.data


def _rows(driver: Any) -> list[Any]:
    from selenium.webdriver.common.by import By

    return driver.find_elements(By.CSS_SELECTOR, "#rows tr")


def _cell(tr: Any, key: str) -> str:
    from selenium.webdriver.common.by import By

    return str(tr.find_element(By.CSS_SELECTOR, f'td[data-key="{key}"]').text)


def _header(driver: Any, key: str) -> Any:
    from selenium.webdriver.common.by import By

    return driver.find_element(By.CSS_SELECTOR, f'#head th[data-key="{key}"]')


def _select(driver: Any, element_id: str, value: str) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    Select(driver.find_element(By.ID, element_id)).select_by_value(value)


def test_loads_from_file_without_errors_or_network(page: tuple[Any, dict[str, Any]]) -> None:
    driver, _ = page
    assert driver.title == "SP-VTP leaderboard"
    errors = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]  # a blocked fetch would be one too
    assert errors == []
    urls = []
    for entry in driver.get_log("performance"):
        msg = json.loads(entry["message"])["message"]
        if msg["method"] == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    assert urls and all(u.startswith(("file://", "data:")) for u in urls), urls


def test_one_row_per_valid_submission_in_ranked_order(page: tuple[Any, dict[str, Any]]) -> None:
    driver, data = page
    _select(driver, "scope", "all")
    _select(driver, "condition", "correct")
    view = data["rankings"]["all|correct"]
    rows = _rows(driver)
    assert [r.get_attribute("data-id") for r in rows] == view["order"]
    assert len(rows) == len(data["entries"]) == 4


def test_ties_render_as_ties(page: tuple[Any, dict[str, Any]]) -> None:
    driver, data = page
    ranks = [_cell(r, "rank") for r in _rows(driver)]
    assert ranks == ["1", "2", "2", "4"]
    tied = [r for r in _rows(driver) if "tie" in (r.find_element("css selector", "td.rank").get_attribute("class"))]
    assert len(tied) == 2


def test_html_special_model_name_is_text(page: tuple[Any, dict[str, Any]]) -> None:
    from selenium.common.exceptions import NoAlertPresentException

    driver, data = page
    names = [_cell(r, "model") for r in _rows(driver)]
    assert SPECIAL_NAME in names
    with pytest.raises(NoAlertPresentException):
        driver.switch_to.alert.text  # noqa: B018 - the access is the check
    gamma = next(e for e in data["entries"] if e["model"] == SPECIAL_NAME)
    heading = driver.find_element("css selector", f"#{gamma['id']} h3")
    assert heading.text == SPECIAL_NAME


def test_clicking_a_header_resorts(page: tuple[Any, dict[str, Any]]) -> None:
    driver, data = page
    fde = {e["id"]: e["views"]["all|correct"]["metrics"]["fde_cm"] for e in data["entries"]}
    _header(driver, "fde_cm").click()
    ids = [r.get_attribute("data-id") for r in _rows(driver)]
    assert [fde[i] for i in ids] == sorted(fde[i] for i in ids)
    _header(driver, "fde_cm").click()
    ids = [r.get_attribute("data-id") for r in _rows(driver)]
    assert [fde[i] for i in ids] == sorted((fde[i] for i in ids), reverse=True)
    _header(driver, "authors").click()
    authors = [_cell(r, "authors") for r in _rows(driver)]
    assert authors == sorted(authors) and len(set(authors)) == 4
    _header(driver, "rank").click()
    assert [r.get_attribute("data-id") for r in _rows(driver)] == data["rankings"]["all|correct"]["order"]


def test_scene_and_condition_switch_change_the_numbers(page: tuple[Any, dict[str, Any]]) -> None:
    driver, data = page
    shown_all = {r.get_attribute("data-id"): _cell(r, "fde_cm") for r in _rows(driver)}
    _select(driver, "scope", "scene1")
    rows = _rows(driver)
    assert [r.get_attribute("data-id") for r in rows] == data["rankings"]["scene1|correct"]["order"]
    by_id = {e["id"]: e for e in data["entries"]}
    for r in rows:
        v = by_id[r.get_attribute("data-id")]["views"]["scene1|correct"]
        assert _cell(r, "fde_cm") == f"{v['metrics']['fde_cm']:.2f} ± {v['std']['fde_cm']:.2f}"
    assert {r.get_attribute("data-id"): _cell(r, "fde_cm") for r in rows} != shown_all
    _select(driver, "condition", "swap")
    rows = _rows(driver)
    assert len(rows) == 1 and _cell(rows[0], "model") == "alpha"
    _select(driver, "scope", "all")
    _select(driver, "condition", "correct")
    assert len(_rows(driver)) == 4


def test_phase_switch_shows_the_phase_numbers_without_ranks(page: tuple[Any, dict[str, Any]]) -> None:
    driver, data = page
    _select(driver, "phase", "phase/transport")
    rows = _rows(driver)
    by_id = {e["id"]: e for e in data["entries"]}
    assert len(rows) == 4 and all(_cell(r, "rank") == "\u2013" for r in rows)
    fde = [by_id[r.get_attribute("data-id")]["phases"]["phase/transport"]["all|correct"]["metrics"]["fde_cm"]
           for r in rows]
    assert fde == sorted(fde)
    for r, v in zip(rows, fde):
        assert _cell(r, "fde_cm").startswith(f"{v:.2f} ± ")
    assert "ordered by value only" in driver.find_element("id", "view-note").text
    _select(driver, "phase", "")
    assert [_cell(r, "rank") for r in _rows(driver)] == ["1", "2", "2", "4"]


def test_row_links_to_its_detail_section(page: tuple[Any, dict[str, Any]]) -> None:
    driver, data = page
    first = _rows(driver)[0]
    first.find_element("css selector", "td.model a").click()
    target = data["rankings"]["all|correct"]["order"][0]
    assert driver.execute_script("return location.hash") == f"#{target}"
    section = driver.find_element("id", target)
    assert "Per seed" in section.text and section.find_elements("css selector", "img")


def _ids(driver: Any) -> list[str]:
    return [str(r.get_attribute("data-id")) for r in _rows(driver)]


def test_first_click_on_a_higher_is_better_column_sorts_high_first(page: tuple[Any, dict[str, Any]]) -> None:
    """Planted bug: the first click on S@10 (higher is better) sorting ascending."""
    driver, data = page
    _select(driver, "scope", "all")
    _select(driver, "condition", "correct")
    _select(driver, "phase", "")
    s10 = {e["id"]: e["views"]["all|correct"]["metrics"]["s10_pct"] for e in data["entries"]}
    assert len(set(s10.values())) > 1  # the order can be wrong
    _header(driver, "s10_pct").click()
    shown = [s10[i] for i in _ids(driver)]
    assert shown == sorted(s10.values(), reverse=True)
    _header(driver, "s10_pct").click()
    assert [s10[i] for i in _ids(driver)] == sorted(s10.values())
    _header(driver, "rank").click()
    assert _ids(driver) == data["rankings"]["all|correct"]["order"]


def test_scene_view_reliance_columns_come_from_the_scene(page: tuple[Any, dict[str, Any]]) -> None:
    """Under a scene, the ΔFDE columns are that scene's (issue 15, section 8), not the all-scenes numbers."""
    driver, data = page
    alpha = next(e for e in data["entries"] if e["folder"] == "alpha")
    for scope in data["scopes"]:
        _select(driver, "scope", scope)
        row = next(r for r in _rows(driver) if r.get_attribute("data-id") == alpha["id"])
        rel = alpha["reliance"][scope]["swap"]
        assert _cell(row, "rel:swap").split()[0] == f"{rel['delta']:+.2f}", scope
    _select(driver, "scope", "all")


def test_phase_view_order_follows_the_metric_direction(page: tuple[Any, dict[str, Any]], lb_built: tuple[Any, Path],
                                                       lb_submissions: Path, tiny_gt: Path,
                                                       tmp_path_factory: pytest.TempPathFactory) -> None:
    """Planted bug: the phase view's order (no tiers: by the primary metric) ignoring the metric's direction.

    On a page ranked by S@10 (higher is better) a phase view lists the highest S@10 first.
    """
    from spvtp_bench.reporting.leaderboard import build_leaderboard, write_site
    from tests.reporting.fake_submissions import RESAMPLES

    driver, _ = page
    board, site = lb_built
    cache = next(iter(board.checks[0].scores.values())).entry.parent  # the scored entries: nothing is rescored
    s10_site = tmp_path_factory.mktemp("s10site")
    s10 = build_leaderboard(lb_submissions, gt_dir=tiny_gt, metric="s10_pct", resamples=RESAMPLES, cache_dir=cache,
                            figures=False)
    write_site(s10, s10_site)
    try:
        driver.get((s10_site / "index.html").resolve().as_uri())
        checked = 0
        for group in [p["key"] for p in s10.data["phases"]]:
            _select(driver, "phase", group)
            by_id = {e["id"]: e["phases"][group]["all|correct"]["metrics"]["s10_pct"] for e in s10.data["entries"]
                     if "all|correct" in e["phases"][group]}
            want = sorted(by_id, key=lambda i: (by_id[i] is None, -(by_id[i] or 0.0), i))  # missing values last
            assert _ids(driver) == want, group
            checked += len({v for v in by_id.values() if v is not None}) > 1
        assert checked  # some view where the direction matters
    finally:
        driver.get((site / "index.html").resolve().as_uri())


@pytest.fixture(scope="module")
def mixed_seeds_page(browser: Any, tiny_gt: Path, tmp_path_factory: pytest.TempPathFactory) -> Any:
    """One submission: the correct prompt at seeds 42, 0 and 1, the swap intervention at seed 0 only."""
    import numpy as np

    from spvtp_bench.reporting.leaderboard import build_leaderboard, write_site
    from spvtp_bench.submission import load_gt, write_predictions
    from tests.reporting.fake_submissions import card, noisy

    gt = load_gt(tiny_gt)
    base = tmp_path_factory.mktemp("lbseeds")
    d = base / "submissions" / "solo"
    d.mkdir(parents=True)
    (d / "submission.json").write_text(json.dumps(card("solo")))
    n = len(gt.sample_ids)
    for s in (42, 0, 1):
        conds = ["correct"] * n + (["swap"] * n if s == 0 else [])
        acts = np.concatenate([noisy(gt, s, 0.01)] + ([noisy(gt, 100 + s, 0.03)] if s == 0 else []))
        write_predictions(d / f"seed{s}.parquet", np.concatenate([gt.sample_ids] * (2 if s == 0 else 1)), acts,
                          gt.protocol_id, "solo", seed=s, condition=conds, variant="bbox")
    board = build_leaderboard(base / "submissions", gt_dir=tiny_gt, resamples=1000, cache_dir=base / "cache")
    write_site(board, base / "site")
    browser.get((base / "site" / "index.html").resolve().as_uri())
    return browser


def test_the_seeds_column_counts_the_views_seeds(mixed_seeds_page: Any) -> None:
    driver = mixed_seeds_page
    (row,) = _rows(driver)
    assert _cell(row, "seeds") == "3"
    _select(driver, "condition", "swap")
    (row,) = _rows(driver)
    assert _cell(row, "seeds") == "1"  # the view's seeds, not the entry's three
    _select(driver, "condition", "correct")
