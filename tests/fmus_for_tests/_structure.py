"""Helper for the test FMUs: write ModelStructure dependencies that pythonfmu leaves out.

pythonfmu lists outputs without a ``dependencies`` attribute, which FMI 2 reads as
"depends on every input". ``DEPENDS`` on the slave class maps an output name to the
names of the inputs it depends on directly (empty: none); ``UNITS`` maps a variable
name to its unit (pythonfmu 0.7 has no unit argument).
"""

from xml.etree.ElementTree import Element


def add_dependencies(slave, root):
    names = [v.name for v in slave.vars.values()]
    for u in root.iter("Unknown"):
        name = names[int(u.get("index")) - 1]
        deps = slave.DEPENDS.get(name)
        if deps is not None:
            u.set("dependencies", " ".join(str(names.index(d) + 1) for d in deps))
            u.set("dependenciesKind", " ".join("dependent" for _ in deps))
    units = getattr(slave, "UNITS", {})
    if units:
        defs = Element("UnitDefinitions")
        for unit in sorted(set(units.values())):
            defs.append(Element("Unit", name=unit))
        root.insert(list(root).index(root.find("CoSimulation")) + 1, defs)
        for sv in root.iter("ScalarVariable"):
            if sv.get("name") in units:
                sv[0].set("unit", units[sv.get("name")])
    return root
