"""Robots behind one small protocol (:class:`~pipeline.runtime.robots.base.Robot`): the
pybullet simulation (``sim``), the KUKA Sunrise Toolbox client (``kst://HOST[:PORT]``) and a
command logger (``dry``). :func:`~pipeline.runtime.robots.base.open_robot` builds one from a spec."""
