"""The stage layer's lazy-import table (locbench.stages._MODULES) agrees with the code: every
public function of a stage module is listed under that module and nothing else is. And the
README's one name (Code layout): rule X of workflow/rules/F.smk runs the adapter
workflow/scripts/S.py, which imports the stage S of locbench.stages, defined in
stages/F.py (and listed there by the table), where S is X, or, for rules that share one
adapter, the name each of theirs begins with. The table promises to stay in sync with the
`def`s; these tests keep the promises."""
from __future__ import annotations

import ast
import itertools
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


def script_rules(path: Path) -> list[tuple[str, str]]:
    """(rule name, script stem) of each rule of a rules file that runs a script. A rule made in
    a loop (`rule:` with `name: f"..."`) counts once per value of each loop over a literal
    tuple, other placeholders left as `<name>`: figure_{_task}_{_feature} under
    `for _task in ("task2a", "task2b")` is figure_task2a_<_feature> and figure_task2b_<_feature>."""
    text = path.read_text()
    loops = {name: ast.literal_eval(values)
             for name, values in re.findall(r"^\s*for (\w+) in (\([^)]*\)):", text, re.M)}
    found = []
    for block in re.split(r"^(?=[ \t]*rule(?: \w+)?:)", text, flags=re.M)[1:]:
        script = re.search(r'script:\s*\n\s*"\.\./scripts/(\w+)\.py"', block)
        if script is None:
            continue
        named = re.match(r"\s*rule (\w+):", block) or \
            re.match(r'\s*rule:\s*\n\s*name:\s*\n\s*f?"([^"]+)"', block)
        assert named, f"{path.name}: a script rule without a name: {block[:200]}"
        template = named.group(1)
        placeholders = re.findall(r"{(\w+)}", template)
        for values in itertools.product(*(loops.get(p, [f"<{p}>"]) for p in placeholders)):
            name = template
            for placeholder, value in zip(placeholders, values):
                name = name.replace(f"{{{placeholder}}}", value)
            found.append((name, script.group(1)))
    return found


def test_every_script_rule_runs_the_stage_of_its_name_from_the_module_of_its_file():
    """Rule X of rules/F.smk: its adapter scripts/S.py imports stages.S (and no other stage), S
    is X or the start of X's name (rules sharing one adapter), and S is defined in stages/F.py,
    where the table has it. A rule named as a stage runs that stage; every stage has a rule."""
    served = set()
    for rules in sorted(RULES.glob("*.smk")):
        module = rules.stem
        for rule, script in script_rules(rules):
            assert (STAGES / f"{module}.py").is_file(), \
                f"workflow/rules/{rules.name} has script rules but no stages/{module}.py"
            where = f"rule {rule} of workflow/rules/{rules.name}"
            assert rule == script or (rule.startswith(script) and rule not in stages._MODULE_OF), \
                f"{where} runs workflow/scripts/{script}.py, not {rule}.py"
            text = (SCRIPTS / f"{script}.py").read_text()
            imported = re.findall(r"^from locbench\.stages import ([\w, ]+)$", text, re.M)
            assert imported == [script], \
                f"workflow/scripts/{script}.py imports {imported} of locbench.stages, not {script}"
            assert script in public_functions(STAGES / f"{module}.py"), \
                f"{where}: stage {script} is not defined in stages/{module}.py"
            assert stages._MODULE_OF.get(script) == module, \
                f"{where}: stages._MODULES lists {script} under {stages._MODULE_OF.get(script)}"
            assert callable(getattr(stages, script))
            served.add(script)
    assert len(served) >= 40
    assert served == set(stages._MODULE_OF), \
        f"stages no rule runs: {sorted(set(stages._MODULE_OF) - served)}"
