"""The stage layer's lazy-import table (locbench.stages._MODULES) agrees with the code: every
public function of a stage module is listed under that module and nothing else is, and every
script rule's adapter imports a stage that the table knows. The table promises to stay in sync
with the `def`s; this test keeps the promise."""
from __future__ import annotations

import ast
import re
from pathlib import Path

from locbench import stages

REPO = Path(__file__).resolve().parents[1]
STAGES = REPO / "workflow" / "scripts" / "locbench" / "stages"
RULES = REPO / "workflow" / "rules"
SCRIPTS = REPO / "workflow" / "scripts"


def public_functions(path: Path) -> set[str]:
    """Top-level public functions, and the names bound to one (a generic stage serving
    several rules, as the gathering rules' `localization_table = ... = _concat_tables`)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    defined = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
    names = {name for name in defined if not name.startswith("_")}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Name) \
                and node.value.id in defined:
            names |= {t.id for t in node.targets if isinstance(t, ast.Name)}
    return names


def test_the_lazy_import_table_lists_every_stage_function_of_each_module():
    modules = {p.stem for p in STAGES.glob("*.py") if p.stem != "__init__"}
    assert set(stages._MODULES) == modules
    for module in sorted(modules):
        assert sorted(stages._MODULES[module]) == sorted(public_functions(STAGES / f"{module}.py")), \
            f"stages/{module}.py defines other public functions than stages._MODULES lists"
    listed = [name for names in stages._MODULES.values() for name in names]
    assert len(listed) == len(set(listed)), "a stage is listed under two modules"


def test_every_script_rule_runs_a_stage_of_the_table():
    scripts = set()
    for rules in RULES.glob("*.smk"):
        scripts |= set(re.findall(r'script:\s*\n\s*"\.\./scripts/([\w]+)\.py"', rules.read_text()))
    assert len(scripts) >= 40
    for script in sorted(scripts):
        text = (SCRIPTS / f"{script}.py").read_text()
        imported = re.findall(r"^from locbench\.stages import (\w+)", text, re.M)
        assert imported, f"workflow/scripts/{script}.py imports no stage"
        for name in imported:
            assert name in stages._MODULE_OF, f"{script}.py: stage {name} is not in the table"
            assert callable(getattr(stages, name))
