"""The paper's grammar exactly as its listing "Standardized Formal Grammar Definition" prints it.

``grammars/default.json`` holds the same rules; a test keeps the two identical. Load it with
``--grammar grammars.paper_listing:grammar_rules``.
"""

grammar_rules = {
    "B":   [["b", ["SEL"]], ["b", ["SEQ"]]],
    "SEL": [["sel", ["SEQn", "As"]], ["sel", ["SEQn"]]],
    "SEQn":[["SEQ", "SEQn"], ["SEQ"]],
    "SEQ": [["seq", ["Pn", "A"]], ["seq", ["As", "Pn", "A"]]],
    "b":   ["BehaviorTree", ["children_nodes"]],
    "sel": ["Selector", ["children_nodes"]],
    "seq": ["Sequence", ["children_nodes"]],
    "A":   [["aa", "sa"], ["aa"], ["sa"]],
    "As":  [["aa"], ["sa"]],
    "aa":  ["ActuatorAction"],
    "sa":  ["StateAction"],
    "Pn":  [["p", "Pn"], ["p"], []],
    "p":   ["Condition"]
}  # fmt: skip
