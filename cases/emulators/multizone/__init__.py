"""Reduced-order physics of BOPTEST's ``multizone_office_simple_air`` by responsibility; the
public interface is :mod:`cases.emulators.multizone_office_simple_air`.
"""
