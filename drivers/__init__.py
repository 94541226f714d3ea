"""Devices, simulation and recordings turned into `workbench.ScanBlock` streams and back.

Only this package imports `serial`. It may import the workbench core, never its CLI or outputs.
"""
