"""The methods of the paper's comparisons, one module each, behind one interface
(``dads.method.Method``): ``dads`` (the paper's method), ``diayn`` (DIAYN's skill discriminator),
``hierarchical`` (a meta-controller over a run's frozen skills), ``gcrl`` (goal-conditioned SAC)
and ``mbrl`` (PETS-style model-based RL). ``METHODS`` below is the only list of them; importing
``dads`` registers them (``dads.method.register``). Adding a method is one module and one line
here (docs/architecture.md, "Adding a method")."""

from dads.method import Method, register
from dads.methods import dads, diayn, gcrl, hierarchical, mbrl

METHODS: tuple[Method, ...] = (dads.METHOD, diayn.METHOD, hierarchical.METHOD, gcrl.METHOD, mbrl.METHOD)

for _method in METHODS:
    register(_method)
