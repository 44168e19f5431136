"""The anti-swing laws; ``table.LAWS`` holds them by the names in the schema's ``LAW_NAMES``.

The names are written once, in :data:`ppcdm_ctrl.model.params.LAW_NAMES` (the model layer, so
that loading a config validates ``controller.law`` without importing the control layer); each
names the module here that holds it as ``LAW`` (a :class:`~ppcdm_ctrl.control.laws.base.Law`).
A new law is one module and its name in that list (plus a config section if it has gains).
The controller, the CLI's choices and the sweeps take the names from this table.
"""
