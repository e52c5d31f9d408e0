"""The small chains of the attitude tests: the uneven one (three modules, six joints), with or
without reaction wheels, and its start and goal states; the one-joint chain whose base's turn is a
function of its joint. tests/planning and tests/sim share them (tests/ is on sys.path: its
conftest.py's folder)."""

ROW = (
    "alpha_deg = 90.0\na_m = 0.0\nd_m = {d}\ntheta_offset_deg = 90.0\nq_min_deg = -90.0\n"
    "q_max_deg = 90.0\nvelocity_max_deg_s = 10.0\nacceleration_max_deg_s2 = 5.0\n"
    "jerk_max_deg_s3 = 10.0\n"
)
FIXED = "fixed = true\nalpha_deg = 180.0\na_m = 0.0\nd_m = 0.0\ntheta_deg = 0.0\n"
UNEVEN = (
    "mass_kg = 35.0\ninertia_kg_m2 = [[0.9, 0.05, -0.02], [0.05, 0.7, 0.03], [-0.02, 0.03, 0.5]]\n"
    "com_offset_m = [0.03, -0.02, 0.04]\n"
)
WHEELS = "[attitude_control]\nmomentum_max_N_m_s = 0.5\ntorque_max_N_m = [0.05, 0.05, 0.05]\n\n"
GOAL_DEG = [15.0, -10.0, 5.0, 5.0, 10.0, 0.0]


def small_chain_text(wheels: str = "") -> str:
    """base, a1 (35 kg, full inertia, centre of mass 5.4 cm off) and b1: three joints a side
    (tests/sim's uneven chain), with ``wheels`` (an attitude_control table) when given."""
    text = 'name = "small_uneven"\n\n' + wheels
    for name, side, link, extra in (
        ("base", "base", 0, ""),
        ("a1", "a", 3, UNEVEN),
        ("b1", "b", 4, ""),
    ):
        text += f'[[modules]]\nname = "{name}"\nside = "{side}"\nlink = {link}\n'
        text += f"radius_m = 0.3464101615137755\n{extra}\n"
    for d in (0.0, 0.0, 0.8):
        text += "[[side_a]]\n" + ROW.format(d=d) + "\n"
    text += "[[side_b]]\n" + FIXED + "\n"
    for d in (0.0, 0.0, 0.8):
        text += "[[side_b]]\n" + ROW.format(d=d) + "\n"
    return text


def write_pair(folder, chain_text: str, name: str = "small"):
    """The chain file and the start (all zeros) and goal states: the free motion turns the base
    6.2 deg."""
    (folder / f"{name}.toml").write_text(chain_text)
    start, goal = folder / f"{name}_start.toml", folder / f"{name}_goal.toml"
    start.write_text(f'chain = "{name}.toml"\nq_deg = {[0.0] * 6}\n')
    goal.write_text(f'chain = "{name}.toml"\nq_deg = {GOAL_DEG}\n')
    return folder / f"{name}.toml", start, goal


def write_one_joint_pair(folder):
    """A chain of one joint (base, a1, b1 on a fixed row) and states at 0 and 40 deg: the base's
    attitude is a function of that joint, so no path between them holds or keeps it. Returns the
    start and goal files."""
    row = (
        "alpha_deg = 0.0\na_m = 0.0\nd_m = 0.8\ntheta_offset_deg = 90.0\nq_min_deg = -90.0\n"
        "q_max_deg = 90.0\nvelocity_max_deg_s = 10.0\nacceleration_max_deg_s2 = 5.0\n"
        "jerk_max_deg_s3 = 10.0\n"
    )
    module = '[[modules]]\nname = "{}"\nside = "{}"\nlink = {}\nradius_m = 0.3464\n\n'
    text = 'name = "one"\n\n' + module.format("base", "base", 0) + module.format("a1", "a", 1)
    text += module.format("b1", "b", 1) + "[[side_a]]\n" + row + "\n[[side_b]]\n"
    text += "fixed = true\nalpha_deg = 180.0\na_m = 0.0\nd_m = 0.8\ntheta_deg = 0.0\n"
    (folder / "one.toml").write_text(text)
    for name, q in (("start", 0.0), ("goal", 40.0)):
        (folder / f"{name}.toml").write_text(f'chain = "one.toml"\nq_deg = [{q}]\n')
    return folder / "start.toml", folder / "goal.toml"
