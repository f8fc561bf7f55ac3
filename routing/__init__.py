"""From a board's layout to plans: convex regions, the graph G_s, sequences and actions.

``decompose`` splits the board into convex regions, ``graph`` builds G_s, ``encode`` turns a
cable path into its sequence of vertices, ``levenshtein`` is the paper's modified edit
distance and ``planner`` turns its edits into pick-and-place actions in board mm;
``moves`` turns plans into executable moves and offers the improved planner's candidates,
``lookahead`` is the improved planner's choice and ``predict`` the models it predicts a move's
result with; ``rules`` chooses among the same kinds of move (and those of ``rule_moves``) by
rules and the closed loop's memory, without a model.
"""

from routing.encode import encode_path, reduce_slack, validate_sequence
from routing.graph import build_graph
from routing.planner import plan

__all__ = ["build_graph", "encode_path", "plan", "reduce_slack", "validate_sequence"]
