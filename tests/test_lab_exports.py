"""A rheology lab's exports, fitted as they are written: units, raw stresses, extra columns, encodings, spreadsheets.

Every lab file here holds the same twelve points as one file written by hand in SI (`si_file`),
in the lab's units; each fits with only ``columns`` maps at the optimum of the SI file. The
points are made by the model (eps = 0.93, a = 6) with a fixed pseudo-random scatter of 4 %.
"""

import dataclasses
import json
import sys

import numpy as np
import pytest

import granjax
from granjax import data, fit, posterior
from tests.support import commands
from tests.test_data import problems_of

EPS, A = 0.93, 6.0
SHEAR_RATES = ("20", "100", "500", "2000")
GROUPS = (("water", "1", "55,5"), ("mixture", "7", "55,5"), ("water", "1", "37,5"))
"""(fluid, viscosity in mPa s, nu in % with a decimal comma), each at every shear rate."""
PRESSURES_KPA = ("0.25", "0.5", "1.25", "2.5")
GERMAN = {"shear_rate": "Scherrate", "viscosity": "Viskosität", "rho_p": "Dichte", "d": "Durchmesser",
          "nu": "Konzentration", "mu": "Reibung", "mu_err": "Fehler", "fluid": "Fluid"}
RAW = {"shear_rate": "shear rate", "shear_stress": "shear stress", "pressure": "normal stress",
       "shear_stress_err": "shear stress error", "pressure_err": "normal stress error"}


def points():
    """The points in the lab's units, as text: shear rate, viscosity, nu, fluid, s (Pa), p (kPa), s_err, p_err."""
    rows = [(rate, viscosity, nu, fluid, p) for fluid, viscosity, nu in GROUPS
            for rate, p in zip(SHEAR_RATES, PRESSURES_KPA)]
    N = granjax.flow_bagnold_number(
        np.array([float(nu.replace(",", ".")) / 100 for *_, nu, _, _ in rows]), 1000.0, 1.3e-3,
        np.array([float(rate) for rate, *_ in rows]), np.array([float(viscosity) * 1e-3 for _, viscosity, *_ in rows]))
    nu = np.array([float(row[2].replace(",", ".")) / 100 for row in rows])
    scatter = np.exp(0.04 * np.sin(np.arange(len(rows)) * 2.3))
    mu = np.asarray(granjax.mu(N, EPS, A, nu)) * scatter
    return [(rate, viscosity, nu_text, fluid, f"{m * float(p) * 1e3:.6g}", p, f"{0.03 * m * float(p) * 1e3:.3g}",
             f"{0.02 * float(p):.3g}") for (rate, viscosity, nu_text, fluid, p), m in zip(rows, mu)]


def si_values():
    """The same points in SI, each number as the lab's text reads: mu = s/p and mu_err to first order."""
    table = []
    for rate, viscosity, nu, fluid, s, p, s_err, p_err in points():
        s, p, s_err, p_err = float(s), float(p) * 1e3, float(s_err), float(p_err) * 1e3
        mu = s / p
        table.append((float(rate), float(viscosity) * 1e-3, float(nu.replace(",", ".")) / 100, fluid, mu,
                      float(mu * np.hypot(s_err / s, p_err / p))))
    return table


def german_export():
    """A spreadsheet's CSV export in a German locale: cp1252, CRLF, semicolons, decimal commas, a units row,
    columns of the lab's own, a '#' in a comment cell, blank separator lines and rows of bare separators."""
    lines = ["# Messung vom 3.12.2026, Rheometer MCR 502, Platte-Platte",
             "Scherrate;Viskosität;Dichte;Durchmesser;Konzentration;Reibung;Fehler;Fluid;Temperatur;Kommentar",
             "[1/s];[mPa s];[g/cm^3];[mm];[%];[-];[-];;[°C];"]
    for k, ((rate, viscosity, nu, fluid, *_), (*_, mu, mu_err)) in enumerate(zip(points(), si_values())):
        comment = "Probe #2 neu eingefüllt" if k == 4 else ""
        lines.append(";".join([rate, viscosity, "1", "1,3", nu, repr(mu).replace(".", ","),
                               repr(mu_err).replace(".", ","), fluid, "21,5", comment]))
        if k % 4 == 3:
            lines += ["", ";;;;;;;;;"]
    return "\r\n".join(lines).encode("cp1252") + b"\r\n"


def raw_stresses():
    """A rheometer's raw quantities, in mixed units: d in mm, viscosity in mPa s, rho_p in g/cm^3, nu in %,
    s in Pa and p in kPa with their standard deviations, a run id beside them."""
    lines = ["shear rate [1/s],viscosity (mPa s),rho_p [g/cm^3],d [mm],nu [%],shear stress [Pa],normal stress [kPa],"
             "shear stress error [Pa],normal stress error [kPa],fluid,run"]
    for k, (rate, viscosity, nu, fluid, s, p, s_err, p_err) in enumerate(points()):
        lines.append(",".join([rate, viscosity, "1", "1.3", nu.replace(",", "."), s, p, s_err, p_err, fluid,
                               f"R{k:03d}"]))
    return "\n".join(lines) + "\n"


def si_file(folder):
    path = folder / "si.csv"
    rows = [",".join([repr(rate), repr(viscosity), "1000", "0.0013", repr(nu), repr(mu), repr(mu_err), fluid])
            for rate, viscosity, nu, fluid, mu, mu_err in si_values()]
    path.write_text("shear_rate,viscosity,rho_p,d,nu,mu,mu_err,fluid\n" + "\n".join(rows) + "\n")
    return path


def workbook(folder):
    """An .xlsx whose first sheet holds the points (a comment row, units in the header, a column of the lab's)."""
    openpyxl = pytest.importorskip("openpyxl")
    book = openpyxl.Workbook()
    sheet = book.active
    sheet.title = "Messung"
    book.create_sheet("Notizen")["A1"] = "Probenvorbereitung: siehe Laborbuch S. 12"
    sheet.append(["# Rheometer MCR 502"])
    sheet.append([])
    sheet.append(["shear_rate [1/s]", "viscosity [mPa s]", "rho_p [g/cm^3]", "d [mm]", "nu [%]", "mu", "mu_err",
                  "fluid", "Temperatur [°C]"])
    for rate, viscosity, nu, fluid, mu, mu_err in si_values():
        sheet.append([float(rate), viscosity * 1e3, 1.0, 1.3, nu * 100, mu, mu_err, fluid, 21.5])
    path = folder / "lab.xlsx"
    book.save(path)
    return path


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lab")
    (folder / "export.csv").write_bytes(german_export())
    (folder / "raw.csv").write_text(raw_stresses())
    return {"si": si_file(folder), "export": folder / "export.csv", "raw": folder / "raw.csv",
            "xlsx": workbook(folder)}


@pytest.fixture(scope="module")
def reference(files):
    result = fit.fit(files["si"])
    assert result.trusted and abs(result["eps"] - EPS) < 3 * result.std["eps"] and abs(result["a"] - A) < 3 * result.std["a"]
    return result


def assert_same_optimum(result, reference):
    assert result.trusted
    np.testing.assert_allclose(result.chi2, reference.chi2, rtol=1e-9)
    for name in ("eps", "a"):
        np.testing.assert_allclose(result[name], reference[name], rtol=1e-9, err_msg=name)
        np.testing.assert_allclose(result.std[name], reference.std[name], rtol=1e-6, err_msg=name)


def test_each_lab_file_reads_as_the_si_file(files):
    si = data.load(files["si"])
    export = data.load(files["export"], columns=GERMAN)
    raw = data.load(files["raw"], columns=RAW)
    book = data.load(files["xlsx"])
    for dataset in (export, raw, book):
        for field in ("N", "mu", "nu", "mu_err"):
            np.testing.assert_allclose(getattr(dataset, field), getattr(si, field), rtol=4e-16, err_msg=field)
        assert list(dataset.fluid) == list(si.fluid) and dataset.warnings == ()
    assert export.notes == (
        "read as cp1252 text (taken, the file not being UTF-8; --encoding or encoding= names another)",
        "columns left out (not in the schema): 'Temperatur', 'Kommentar'",
        "converted to SI: viscosity from mPa s (Pa s), rho_p from g/cm^3 (kg/m^3), d from mm (m), nu from % (a pure "
        "number)",
    )
    assert export.comments == ("Messung vom 3.12.2026, Rheometer MCR 502, Platte-Platte",)
    assert list(export.line[:6]) == [4, 5, 6, 7, 10, 11], "blank and bare lines are skipped, each row keeps its line"
    assert raw.notes[0] == "columns left out (not in the schema): 'run'"
    assert raw.notes[-1] == ("mu = shear_stress/pressure at every point; mu_err = mu sqrt((shear_stress_err/"
                             "shear_stress)^2 + (pressure_err/pressure)^2), to first order for independent errors "
                             "(a missing one taken as 0)")
    assert book.comments == ("Rheometer MCR 502",) and list(book.line[:2]) == [4, 5]


def test_each_lab_file_fits_at_the_optimum_of_the_si_file(files, reference):
    assert_same_optimum(fit.fit(files["export"], columns=GERMAN), reference)
    assert_same_optimum(fit.fit(files["raw"], columns=RAW), reference)
    assert_same_optimum(fit.fit(files["xlsx"]), reference)


def test_the_command_fits_the_export_with_column_maps_only(files, reference, tmp_path):
    maps = [argument for column, header in GERMAN.items() for argument in ("--column", f"{column}={header}")]
    completed = commands.in_process("fit_bagnold", ["--data", files["export"], *maps, "--no-plot",
                                                    "--out", tmp_path])
    assert completed.returncode == 0, completed.stderr
    assert "data: columns left out (not in the schema): 'Temperatur', 'Kommentar'" in completed.stdout.splitlines()
    assert "data: read as cp1252 text" in completed.stdout
    record = json.loads((tmp_path / "fit.json").read_text())
    assert record["warnings"] == []
    np.testing.assert_allclose([record["eps"], record["a"], record["chi2"]],
                               [reference["eps"], reference["a"], reference.chi2], rtol=1e-9)


def test_a_diameter_in_mm_read_as_metres_gives_no_result_to_trust_until_its_unit_is_stated(tmp_path):
    maps = [argument for column, header in GERMAN.items() for argument in ("--column", f"{column}={header}")]
    # The units row leaves d's unit out: its values, in mm, are read as metres, and fit as well as in mm.
    unitless = tmp_path / "export.csv"
    unitless.write_bytes(german_export().replace(b";[mm];", b";;", 1))
    completed = commands.in_process("fit_bagnold", ["--data", unitless, *maps, "--no-plot", "--out", tmp_path])
    warning = "d runs to 1.3 m, outside the plausible laboratory range 1e-06 to 0.1 m: is it in mm?"
    assert f"WARNING: data: {warning}" in completed.stderr.splitlines(), completed.stderr
    record = json.loads((tmp_path / "fit.json").read_text())
    assert completed.returncode == 3 and record["warnings"] == record["doubts"] == [warning]
    assert not record["trusted"] and record["converged"] and warning in record["message"]
    assert record["cause"].startswith("the data: a column whose unit they do not state (SI taken)")
    # Where the fit fails as well, the doubt is still said, and stays the likelier cause.
    with pytest.warns(RuntimeWarning, match="no result to trust"):
        result = fit.fit(data.load(unitless, columns=GERMAN), intervals=False)
    stalled = dataclasses.replace(result, status=fit.Status.STALLED)
    assert stalled.message == f"{fit.Status.STALLED.message}; but the data look mis-scaled: {warning}"
    assert stalled.cause == result.cause and not stalled.trusted
    with pytest.warns(RuntimeWarning, match="the data look mis-scaled"):
        comparison = fit.compare(unitless, {"free": {}, "eps held": {"fix": {"eps": 0.93}}}, columns=GERMAN)
    assert comparison.best is None and comparison.table().count("unit in doubt") == 2, comparison.table()
    # A unit stated, SI included, is taken as meant: the warning stays, the doubt goes.
    completed = commands.in_process("fit_bagnold", ["--data", unitless, *maps, "--unit", "d=m", "--no-plot",
                                                    "--out", tmp_path / "stated"])
    record = json.loads((tmp_path / "stated" / "fit.json").read_text())
    assert completed.returncode == 0 and record["trusted"] and record["warnings"] == [warning] and not record["doubts"]
    # Arrays are SI by contract; a frame is as a file, its column names carrying their units.
    pandas = pytest.importorskip("pandas")
    columns = {"shear_rate": [10.0, 100.0], "viscosity": 1e-3, "rho_p": 2500.0, "d": 1.3, "nu": 0.5, "mu": [0.5, 0.4]}
    assert data.BagnoldData.from_arrays(**columns).doubts == ()
    frame = pandas.DataFrame({column: np.broadcast_to(value, 2) for column, value in columns.items()})
    assert data.BagnoldData.from_dataframe(frame).doubts == (warning,)
    assert data.BagnoldData.from_dataframe(frame.rename(columns={"d": "d [m]"})).doubts == ()
    assert data.BagnoldData.from_dataframe(frame, units={"d": "m"}).doubts == ()
    # A pure number's bare header states it: a dilute nu warns, and is no doubt. mu from the stresses is as
    # stated as both their units are.
    dilute = data.BagnoldData.from_dataframe(frame.assign(d=1e-3, nu=0.008))
    assert dilute.warnings and not dilute.doubts
    stresses = frame.drop(columns="mu").assign(d=1e-3, shear_stress=[0.3, 0.25], pressure=[600.0, 600.0])
    assert data.BagnoldData.from_dataframe(stresses).doubts[0].startswith("mu lies between")
    kilo = stresses.rename(columns={"shear_stress": "shear_stress [Pa]", "pressure": "pressure [Pa]"})
    assert data.BagnoldData.from_dataframe(kilo).warnings and not data.BagnoldData.from_dataframe(kilo).doubts


def test_every_plausible_range_warns_once_with_its_likely_slip():
    pandas = pytest.importorskip("pandas")

    def warnings_of(**columns):
        given = {"mu": [0.5, 0.4], "nu": 0.5, "shear_rate": [10.0, 100.0], "viscosity": 1e-3, "rho_p": 2500.0,
                 "d": 1e-3, **columns}
        return data.BagnoldData.from_arrays(**given).warnings

    assert warnings_of() == ()
    assert warnings_of(viscosity=[1.0, 1e4]) == (
        "viscosity runs to 1e+04 Pa s, outside the plausible laboratory range 1e-06 to 1000 Pa s: is it in mPa s?",)
    assert warnings_of(rho_p=2.5) == (
        "rho_p runs down to 2.5 kg/m^3, outside the plausible laboratory range 100 to 25000 kg/m^3: is it in g/cm^3?",)
    assert warnings_of(shear_rate=[1e3, 1e7]) == (
        "shear_rate runs to 1e+07 1/s, outside the plausible laboratory range 0.0001 to 1e+06 1/s: is it in 1/min?",)
    assert warnings_of(d=[1e-9, 1e3]) == (
        "d runs to 1e+03 m, outside the plausible laboratory range 1e-06 to 0.1 m: check its unit",)
    # mu and nu warn only where the whole column is off: one small mu is physics (mu -> 0 as e -> 1).
    assert warnings_of(mu=[0.5, 1e-3], nu=[0.005, 0.5]) == ()
    assert warnings_of(mu=[5e-4, 4e-4]) == ("mu lies between 0.0004 and 0.0005, outside the plausible laboratory range "
                                            "0.01 to 1: is it 1000 times too small (a stress in Pa, the other in "
                                            "kPa)?",)
    # Percent and a thousandfold both bring 22 to 83 into range; only a thousandfold brings 300 to 800.
    assert warnings_of(mu=[22.0, 83.0])[0].endswith("0.01 to 1: is it in %?")
    assert warnings_of(mu=[300.0, 800.0])[0].endswith("is it 1000 times too large (a stress in kPa, the other in Pa)?")
    # Under a % header, a spreadsheet's percent-formatted cells hold fractions: 37.5 % is stored as 0.375.
    percent = pandas.DataFrame({"N": [120.0, 900.0], "mu": [0.5, 0.4], "nu [%]": [0.375, 0.555]})
    assert data.BagnoldData.from_dataframe(percent).warnings == (
        "nu lies between 0.00375 and 0.00555, outside the plausible laboratory range 0.01 to 1: is it a fraction, "
        "not %?",)
    assert warnings_of(nu=[0.00375, 0.00555])[0].endswith("0.01 to 1: check its unit")
    # With its unit stated, the slip is one from that unit: micrometres under a mm header.
    frame = pandas.DataFrame({"shear_rate": [10.0, 100.0], "viscosity": 1e-3, "rho_p": 2500.0, "d [mm]": 1300.0,
                              "nu": 0.5, "mu": [0.5, 0.4]})
    assert data.BagnoldData.from_dataframe(frame).warnings == (
        "d runs to 1.3 m, outside the plausible laboratory range 1e-06 to 0.1 m: is it in um?",)


def write(folder, name, text):
    path = folder / name
    path.write_bytes(text.encode())
    return path


BAD_UNITS = {
    "unparsable": ("d [Zoll pro Woche]", "lab.csv, column 'd': pint cannot read the unit 'Zoll pro Woche' "
                                         "('Zoll' is not defined in the unit registry); d is in m"),
    "a scale in the unit, no power": ("d [1e3 mm]", "lab.csv, column 'd': pint cannot read the unit '1e3 mm'; d is in m"),
    "a product with -": ("d,viscosity [mPa-s]", "lab.csv, column 'viscosity': pint cannot read the unit 'mPa-s'; "
                                              "viscosity is in Pa s (a product is written with a space or *: mPa s)"),
    "a product without a space": ("d,viscosity [mPas]", "lab.csv, column 'viscosity': the unit 'mPas' has the "
                                  "dimension [mass] / [length] / [time] ** 2, not [mass] / [length] / [time]; viscosity "
                                  "is in Pa s ('mPas' is pint's plural of 'mPa', a pressure: write mPa s)"),
    "dimension": ("d [mPa s]", "lab.csv, column 'd': the unit 'mPa s' has the dimension [mass] / [length] / [time], "
                               "not [length]; d is in m"),
    "a power without ^": ("d [mm3]", "lab.csv, column 'd': pint cannot read the unit 'mm3' ('mm3' is not defined in "
                                     "the unit registry); d is in m (powers are written with ^: m^3, s^-1)"),
    "pure number for a length": ("d [-]", "lab.csv, column 'd': the unit '-' has the dimension dimensionless, not "
                                          "[length]; d is in m"),
    # pint reads an angle as a pure number, so rpm would pass for 2 pi/60 1/s, and Hz for 1/s.
    **{f"rotation speed in {unit}": (f"d,shear_rate [{unit}]", f"lab.csv, column 'shear_rate': the unit {unit!r} "
                                     "counts turns or cycles (an angle or Hz), which no column's unit does (a rotation "
                                     "speed becomes a shear rate only through the rheometer's geometry); shear_rate "
                                     "is in 1/s") for unit in ("rpm", "rev/min", "U/min", "Hz", "kHz", "cps")},
    # Brookfield viscometers write centipoise as cps, and cp is a cup to pint.
    **{f"centipoise as {unit}": (f"d,viscosity [{unit}]", f"lab.csv, column 'viscosity': the unit {unit!r} {why}; "
                                 "viscosity is in Pa s (centipoise is cP)")
       for unit, why in (("cps", "counts turns or cycles (an angle or Hz), which no column's unit does (a rotation "
                                 "speed becomes a shear rate only through the rheometer's geometry)"),
                         ("cp", "has the dimension [length] ** 3, not [mass] / [length] / [time]"))},
}


def test_a_unit_quoted_in_its_brackets_is_read():
    pandas = pytest.importorskip("pandas")
    columns = {"shear_rate": [10.0, 20.0], "viscosity": 1e-3, "rho_p": 1000.0, "nu": 0.5, "mu": [0.5, 0.4]}
    quoted = data.BagnoldData.from_dataframe(pandas.DataFrame({**columns, 'd ["mm"]': 1.0}))
    si = data.BagnoldData.from_dataframe(pandas.DataFrame({**columns, "d": 1e-3}))
    assert quoted.notes[0] == 'converted to SI: d from "mm" (m)' and quoted.N.tolist() == si.N.tolist()


@pytest.mark.parametrize("case", BAD_UNITS)
def test_a_bad_unit_exits_2_naming_the_column_and_the_unit(tmp_path, case):
    header, expected = BAD_UNITS[case]
    columns = f"viscosity,rho_p,{header}" if "shear_rate" in header else f"shear_rate,rho_p,{header}" \
        if "viscosity" in header else f"shear_rate,viscosity,rho_p,{header}"
    path = write(tmp_path, "lab.csv", f"{columns},nu,mu\n10,1e-3,1000,1,0.5,0.5\n20,1e-3,1000,1,0.5,0.4\n")
    completed = commands.in_process("fit_bagnold", ["--data", path, "--no-plot", "--out", tmp_path / "out"])
    assert completed.returncode == 2 and completed.stderr.startswith(f"fit_bagnold.py: error: {expected}"), \
        completed.stderr
    assert completed.stderr.count("\n") == 1 and not (tmp_path / "out").exists()


def test_units_from_the_command_line_and_from_python_with_their_errors(tmp_path):
    path = write(tmp_path, "lab.csv", "shear_rate,viscosity,rho_p,d,nu,mu\n10,1,1000,1,50,0.5\n20,1,1000,1,50,0.4\n")
    out = ["--no-plot", "--out", tmp_path / "out"]
    completed = commands.in_process("fit_bagnold", ["--data", path, "--unit", "nu=mm", *out])
    assert completed.returncode == 2 and "lab.csv, column 'nu': the unit 'mm' has the dimension [length], not " \
        "dimensionless; nu is a pure number (-, 1, % or no unit)" in completed.stderr, completed.stderr
    assert problems_of(data.load, path)[0] == "lab.csv, line 2 (data row 1), column 'nu': 50 is outside the valid " \
        "range (0, nu_max = 0.74) (a percentage? give its unit: nu [%] in the header, or --unit nu=%)"
    completed = commands.in_process("fit_bagnold", ["--data", path, "--unit", "mm", *out])
    assert completed.returncode == 2 and "--unit takes NAME=VALUE, e.g. --unit d=mm; not 'mm'" in completed.stderr
    assert problems_of(data.load, path, units={"viscosity": "mPa s", "d": "mm", "nu": "%", "N": "-"}) == [
        "lab.csv: the unit N='-' names no numeric column of the data; the data have shear_rate, viscosity, rho_p, d, "
        "nu, mu"]
    dataset = data.load(path, units={"viscosity": "mPa s", "d": "mm", "nu": "%"})
    si = data.BagnoldData.from_arrays(shear_rate=[10, 20], viscosity=1e-3, rho_p=1000, d=1e-3, nu=0.5, mu=[0.5, 0.4])
    np.testing.assert_allclose(dataset.N, si.N, rtol=4e-16)
    # A unit given twice over, by the file and by the argument, must agree: either could be the slip.
    stated = write(tmp_path, "stated.csv", "shear_rate,viscosity [Pa s],rho_p,d,nu,mu\n[1/s],,,[mm],,\n"
                                           "10,1e-3,1000,1,0.5,0.5\n20,1e-3,1000,1,0.5,0.4\n")
    assert problems_of(data.load, stated, units={"viscosity": "mPa s", "d": "m"}) == [
        "stated.csv, column 'viscosity': the file gives its unit as 'Pa s' and units= (--unit) as 'mPa s'; give it "
        "once", "stated.csv, column 'd': the file gives its unit as 'mm' and units= (--unit) as 'm'; give it once"]
    np.testing.assert_array_equal(data.load(stated, units={"viscosity": "Pa s", "rho_p": "kg/m^3"}).N, si.N)
    # One unit in two spellings agrees: the file's mm, and milli-metre, \u00b5 and u for micro, a product by * or space.
    micro = write(tmp_path, "micro.csv", "shear_rate,viscosity [mPa s],rho_p,d [\u00b5m],nu,mu\n"
                                         "10,1,1000,1000,0.5,0.5\n20,1,1000,1000,0.5,0.4\n")
    for spelled in ({"d": "um"}, {"d": "micrometer", "viscosity": "mPa*s"}, {"d": "\u03bcm"}):
        np.testing.assert_array_equal(data.load(micro, units=spelled).N, si.N)
    np.testing.assert_array_equal(data.load(stated, units={"d": "millimetre"}).N, si.N)
    assert problems_of(data.load, micro, units={"d": "mm"}) == [
        "micro.csv, column 'd': the file gives its unit as '\u00b5m' and units= (--unit) as 'mm'; give it once"]
    completed = commands.in_process("fit_bagnold", ["--data", stated, "--unit", "d=cm", *out])
    assert completed.returncode == 2 and "'mm' and units= (--unit) as 'cm'" in completed.stderr, completed.stderr
    located = write(tmp_path, "minus.csv", "shear_rate,viscosity,rho_p,d [mm],nu,mu\n10,1e-3,1000,1,0.5,0.5\n"
                                           "20,1e-3,1000,-2,0.5,0.4\n")
    assert problems_of(data.load, located) == [
        "minus.csv, line 3 (data row 2), column 'd': -2 mm = -0.002 m is outside the valid range (0, inf)"]


RAW_HEADER = "shear_rate,viscosity,rho_p,d,nu,shear_stress [Pa],pressure [kPa]"
BAD_STRESSES = {
    "s without p": ("shear_rate,viscosity,rho_p,d,nu,shear_stress\n10,1e-3,1000,1e-3,0.5,30\n",
                    "lab.csv: column 'shear_stress' without 'pressure': mu = shear_stress/pressure needs both"),
    "p without s": ("shear_rate,viscosity,rho_p,d,nu,pressure\n10,1e-3,1000,1e-3,0.5,30\n",
                    "lab.csv: column 'pressure' without 'shear_stress': mu = shear_stress/pressure needs both"),
    "mu beside s and p": (f"{RAW_HEADER},mu\n10,1e-3,1000,1e-3,0.5,30,0.1,0.3\n",
                          "lab.csv: give either column 'mu' or the stresses shear_stress and pressure (mu = s/p), not "
                          "both (found mu and shear_stress, pressure): drop 'mu' or drop shear_stress and pressure"),
    "an error without its stress": ("shear_rate,viscosity,rho_p,d,nu,mu,pressure_err\n10,1e-3,1000,1e-3,0.5,0.5,1\n",
                                    "lab.csv: column 'pressure_err' without 'pressure'"),
    "mu_err beside the stresses' errors": (f"{RAW_HEADER},shear_stress_err,mu_err\n10,1e-3,1000,1e-3,0.5,30,0.1,1,0.1\n",
                                           "lab.csv: give either column 'mu_err' or the stresses' errors it follows "
                                           "from, not both (found mu_err and shear_stress_err): drop one"),
    "p <= 0": (f"{RAW_HEADER}\n10,1e-3,1000,1e-3,0.5,30,0.1\n20,1e-3,1000,1e-3,0.5,30,0\n",
               "lab.csv, line 3 (data row 2), column 'pressure': 0 kPa = 0 Pa is outside the valid range (0, inf)"),
    "s < 0": (f"{RAW_HEADER}\n10,1e-3,1000,1e-3,0.5,-30,0.1\n20,1e-3,1000,1e-3,0.5,30,0.1\n",
              "lab.csv, line 2 (data row 1), column 'shear_stress': -30 is outside the valid range (0, inf)"),
}


@pytest.mark.parametrize("case", BAD_STRESSES)
def test_bad_stresses_exit_2_in_one_located_line(tmp_path, case):
    text, expected = BAD_STRESSES[case]
    path = write(tmp_path, "lab.csv", text)
    completed = commands.in_process("fit_bagnold", ["--data", path, "--no-plot", "--out", tmp_path / "out"])
    assert completed.returncode == 2 and f"fit_bagnold.py: error: {expected}" in completed.stderr.splitlines(), \
        completed.stderr
    assert "Traceback" not in completed.stderr


def test_extra_columns_are_left_out_near_misses_refused_and_ignore_silences_one(tmp_path):
    path = write(tmp_path, "lab.csv", "N,mu,nu,mu_error,Temperatur,Run-ID\n100,0.5,0.4,0.1,21,a\n200,0.4,0.4,0.1,22,b\n")
    completed = commands.in_process("fit_bagnold", ["--data", path, "--no-plot", "--out", tmp_path / "out"])
    assert completed.returncode == 2 and "lab.csv: unknown column(s) 'mu_error' (did you mean 'mu_err'?); the known " \
        "columns are" in completed.stderr and "--ignore HEADER" in completed.stderr, completed.stderr
    dataset = data.load(path, ignore=["mu_error"])
    assert dataset.notes == ("columns left out (not in the schema): 'mu_error', 'Temperatur', 'Run-ID'",)
    assert dataset.mu_err is None and list(dataset.mu) == [0.5, 0.4]
    assert problems_of(data.load, path, ignore=["mu_eror"])[0] == "lab.csv: ignore='mu_eror' names no column of the data"


def test_granjax_fit_compare_and_sample_take_columns_units_and_ignore_with_a_path(tmp_path):
    path = write(tmp_path, "lab.csv", "Bagnold,mu,nu,mu_error\n100,0.5,0.4,0.1\n200,0.4,0.4,0.1\n")
    for call in (fit.fit, lambda *args, **kwargs: fit.compare(*args, {"shared": {}}, **kwargs), posterior.sample):
        assert problems_of(call, path, columns={"N": "Bagnold"}, ignore=["mu_error"], units={"nu": "mm"}) == [
            "lab.csv, column 'nu': the unit 'mm' has the dimension [length], not dimensionless; nu is a pure number "
            "(-, 1, % or no unit)"]
    with pytest.raises(TypeError, match="columns, units and ignore are for a file or a data frame, not for a dict"):
        fit.fit({"N": [1.0, 2.0], "mu": [0.5, 0.4], "nu": 0.4}, columns={"N": "x"})


def opendocument(path, rows, hidden=(), name="Tabelle1"):
    """A minimal .ods of one sheet of ``rows``, those numbered (from 1) in ``hidden`` collapsed, as LibreOffice hides
    a row."""
    import zipfile

    def cell(value):
        if isinstance(value, str):
            return f'<table:table-cell office:value-type="string"><text:p>{value}</text:p></table:table-cell>'
        return f'<table:table-cell office:value-type="float" office:value="{value!r}"/>'

    body = "".join("<table:table-row%s>%s</table:table-row>" % (' table:visibility="collapsed"' * (k in hidden),
                                                               "".join(map(cell, row))) for k, row in enumerate(rows, 1))
    namespaces = " ".join(f'xmlns:{prefix}="urn:oasis:names:tc:opendocument:xmlns:{prefix}:1.0"'
                          for prefix in ("office", "table", "text"))
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("mimetype", "application/vnd.oasis.opendocument.spreadsheet", zipfile.ZIP_STORED)
        archive.writestr("META-INF/manifest.xml", (
            '<manifest:manifest xmlns:manifest="urn:oasis:names:tc:opendocument:xmlns:manifest:1.0" '
            'manifest:version="1.2"><manifest:file-entry manifest:full-path="/" manifest:media-type='
            '"application/vnd.oasis.opendocument.spreadsheet"/><manifest:file-entry manifest:full-path="content.xml" '
            'manifest:media-type="text/xml"/></manifest:manifest>'))
        archive.writestr("content.xml", f'<office:document-content {namespaces} office:version="1.2"><office:body>'
                         f'<office:spreadsheet><table:table table:name="{name}">{body}</table:table>'
                         "</office:spreadsheet></office:body></office:document-content>")


def test_hidden_rows_that_hold_data_are_an_error_and_hidden_sheets_are_passed_over(tmp_path):
    """A lab hides the runs it leaves out (by hand, or by a filter): reading them, or not, would be a guess."""
    import zipfile

    openpyxl = pytest.importorskip("openpyxl")
    rows = [["# Rheometer"], ["N", "mu", "nu"], [100, 0.5, 0.4], [200, 0.45, 0.4], ["# run 3 repeated"], [],
            [300, 0.4, 0.4], [400, 0.38, 0.4]]
    book = openpyxl.Workbook()
    for row in rows:
        book.active.append(row)
    for number in (1, 5, 6):  # a comment row and a blank one hidden: no data in them
        book.active.row_dimensions[number].hidden = True
    calculations = book.create_sheet("Rechnung", 0)
    calculations["A1"] = "intermediate values"
    calculations.sheet_state = "hidden"
    book.create_chartsheet("Diagramm", 0)  # a chart sheet holds no cells: not among the sheets read
    book.save(tmp_path / "shown.xlsx")
    shown = data.load(tmp_path / "shown.xlsx")
    assert shown.N.tolist() == [100, 200, 300, 400] and shown.comments == ("Rheometer", "run 3 repeated")
    with pytest.raises(data.DataError, match="sheet 'Rechnung', row 1, 'intermediate values'"):
        data.load(tmp_path / "shown.xlsx", sheet="Rechnung")  # a hidden sheet named is read
    for number in (4, 7, 8):
        book["Sheet"].row_dimensions[number].hidden = True
    book.save(tmp_path / "hidden.xlsx")
    assert problems_of(data.load, tmp_path / "hidden.xlsx") == [
        "hidden.xlsx, sheet 'Sheet', rows 4, 7, 8: hidden (or filtered out), and holding data: granjax reads what a "
        "sheet holds, not what it shows; show the rows to fit them, or delete them to leave them out"]
    # Strict Open XML (Excel's "Strict Open XML Spreadsheet"), with namespaces of its own, and a row of zero height.
    strict = [(b"http://schemas.openxmlformats.org/spreadsheetml/2006/main",
               b"http://purl.oclc.org/ooxml/spreadsheetml/main"),
              (b"http://schemas.openxmlformats.org/officeDocument/2006/relationships",
               b"http://purl.oclc.org/ooxml/officeDocument/relationships"), (b'<row r="7" hidden="1"', b'<row r="7" ht="0"')]
    with zipfile.ZipFile(tmp_path / "hidden.xlsx") as source, zipfile.ZipFile(tmp_path / "strict.xlsx", "w") as copy:
        for part in source.namelist():
            content = source.read(part)
            for before, after in strict * part.startswith("xl/"):
                content = content.replace(before, after)
            copy.writestr(part, content)
    assert problems_of(data.load, tmp_path / "strict.xlsx")[0].startswith(
        "strict.xlsx, sheet 'Sheet', rows 4, 7, 8: hidden (or filtered out), and holding data")
    opendocument(tmp_path / "shown.ods", rows, hidden={1, 6})
    assert data.load(tmp_path / "shown.ods").N.tolist() == [100, 200, 300, 400]
    opendocument(tmp_path / "hidden.ods", rows, hidden={3})
    assert problems_of(data.load, tmp_path / "hidden.ods") == [
        "hidden.ods, sheet 'Tabelle1', row 3: hidden (or filtered out), and holding data: granjax reads what a "
        "sheet holds, not what it shows; show the rows to fit them, or delete them to leave them out"]


def test_spreadsheets_are_located_by_sheet_row_and_column(files, tmp_path, monkeypatch):
    openpyxl = pytest.importorskip("openpyxl")
    book = openpyxl.load_workbook(files["xlsx"])
    book["Messung"]["D6"] = "1,3 mm"
    book["Messung"]["F8"] = None
    book["Messung"]["F9"] = True  # Excel's TRUE is no 1
    path = tmp_path / "bad.xlsx"
    book.save(path)
    assert problems_of(data.load, path, sheet="Messung") == [
        "bad.xlsx, sheet 'Messung', row 8 (data row 5), column 'mu': empty cell",
        "bad.xlsx, sheet 'Messung', row 9 (data row 6), column 'mu': 'True' is not a number",
        "bad.xlsx, sheet 'Messung', row 6 (data row 3), column 'd': '1,3 mm' is not a number",
        "(as the reader gives them, a formula's error value (#DIV/0!, #N/A) and a formula never computed (a file that "
        "no spreadsheet program saved) read as empty cells)",
    ]
    assert problems_of(data.load, path, sheet="Notizen") == [
        "bad.xlsx: missing required column 'mu' (or else the stresses shear_stress and pressure, from which mu = s/p)",
        "bad.xlsx: missing required column 'nu'",
        "bad.xlsx: missing column 'N', or else the flow column(s) shear_rate, viscosity, rho_p, d (N follows from "
        "shear_rate, viscosity, rho_p, d by Eq. 8)",
        "(read as the header: bad.xlsx, sheet 'Notizen', row 1, 'Probenvorbereitung: siehe Laborbuch S. 12'; a title "
        "row above the header? start it with '#')"]
    assert problems_of(data.load, path, sheet="Tabelle1") == [
        "bad.xlsx: no sheet 'Tabelle1'; its sheets are 'Messung', 'Notizen'"]
    book.move_sheet("Notizen", offset=-1)
    book.save(tmp_path / "notes_first.xlsx")
    assert problems_of(data.load, tmp_path / "notes_first.xlsx")[-1] == (
        "(read sheet 'Notizen'; the others are 'Messung': --sheet or sheet= names one)")
    book.create_sheet("Leer", 0)
    book.save(tmp_path / "empty_first.xlsx")
    assert problems_of(data.load, tmp_path / "empty_first.xlsx") == [
        "empty_first.xlsx: sheet 'Leer' has no header and no rows (empty?)",
        "(read sheet 'Leer'; the others are 'Notizen', 'Messung': --sheet or sheet= names one)"]
    # Text cells, as a CSV pasted in a decimal-comma locale makes them, beside numbers: the text's decimal commas read
    # as points. A text cell is data, '#' and line breaks included; a '#' alone on its row is a comment.
    text = openpyxl.Workbook()
    for row in (["# pasted from the rheometer"], ["N", "mu", "nu", "fluid", "series\n(run)"],
                ["120", 0.62, "0,555", "Glycerin, 30%", "#3"], ["3,4e2", "0,41", 0.555, "x", "#7"]):
        text.active.append(row)
    text.save(tmp_path / "text.xlsx")
    text.active.append(["#4", 0.5, 0.555])
    text.save(tmp_path / "hash.xlsx")
    commas = data.load(tmp_path / "text.xlsx")
    assert (commas.N.tolist(), commas.mu.tolist(), commas.nu.tolist(), commas.fluid.tolist(), commas.series.tolist(),
            commas.comments) == ([120, 340], [0.62, 0.41], [0.555, 0.555], ["Glycerin, 30%", "x"], ["#3", "#7"],
                                 ("pasted from the rheometer",))
    assert problems_of(data.load, tmp_path / "hash.xlsx") == [
        "hash.xlsx, sheet 'Sheet', row 5 (data row 3), column 'N': '#4' is not a number"]
    # Text '1,000' beside numbers: one or a thousand? Where no other text cell is a plain decimal comma, no guess.
    thousands = openpyxl.Workbook()
    for row in (["N", "mu", "nu"], [120, 0.62, 0.555], ["1,000", 0.41, 0.555]):
        thousands.active.append(row)
    thousands.save(tmp_path / "thousands.xlsx")
    assert problems_of(data.load, tmp_path / "thousands.xlsx") == [
        "thousands.xlsx, sheet 'Sheet': the text cell '1,000' has a thousands separator or a decimal comma, and no "
        "other cell says which; enter it as a number"]
    thousands.active.append(["3,4e2", 0.3, "0,555"])
    thousands.save(tmp_path / "thousands.xlsx")
    assert data.load(tmp_path / "thousands.xlsx").N.tolist() == [120, 1.0, 340]
    completed = commands.in_process("fit_bagnold", ["--data", path, "--sheet", "Messung", "--no-plot",
                                                    "--out", tmp_path / "out"])
    assert completed.returncode == 2 and "bad.xlsx, sheet 'Messung', row 6 (data row 3), column 'd'" in completed.stderr
    # A file is what its first bytes say: instruments write tab-separated text under .xls.
    (tmp_path / "text.xls").write_text("N\tmu\tnu\n100\t0.5\t0.4\n200\t0.4\t0.4\n", encoding="utf-16")
    as_text = data.load(tmp_path / "text.xls")
    assert as_text.N.tolist() == [100, 200] and as_text.notes == (
        "read as utf-16 text (found; --encoding or encoding= names another)",
        "read as text: no spreadsheet, despite its name")
    (tmp_path / "book.csv").write_bytes(path.read_bytes())
    assert problems_of(data.load, tmp_path / "book.csv") == [
        "book.csv: a spreadsheet (or another zip archive) under a text file's name: give it its ending (.xlsx, .xlsm, "
        ".xls, .ods)"]
    (tmp_path / "page.xls").write_text("<!DOCTYPE html>\n<html><table><tr><td>N</td></tr></table></html>\n")
    assert problems_of(data.load, tmp_path / "page.xls") == [
        "page.xls: an HTML page (a web table saved as a spreadsheet?): open it and save it as CSV or .xlsx"]
    (tmp_path / "page.xls").write_text("<html><table></table></html>\n", encoding="utf-8-sig")
    assert problems_of(data.load, tmp_path / "page.xls")[0].startswith("page.xls: an HTML page")
    (tmp_path / "broken.xlsx").write_bytes(b"PK\x03\x04 not a zip")
    assert problems_of(data.load, tmp_path / "broken.xlsx")[0].startswith("broken.xlsx: cannot be read as a "
                                                                          "spreadsheet")
    monkeypatch.setitem(sys.modules, "python_calamine", None)
    assert problems_of(data.load, path) == [
        "bad.xlsx: reading a spreadsheet needs python-calamine: pip install 'granjax[excel]' (or pip install "
        "python-calamine)"]


def test_every_kind_of_line_end_gives_the_same_points_on_the_same_lines(tmp_path):
    text = "# a lab's file\nN;mu;nu\n[-];[-];[%]\n100;0,5;40\n\n200;0,4;40\n"
    sets = [data.load(write(tmp_path, f"ends{k}.csv", text.replace("\n", end)))
            for k, end in enumerate(("\n", "\r\n", "\r"))]
    for dataset in sets:
        assert list(dataset.line) == [4, 6] and list(dataset.mu) == [0.5, 0.4] and list(dataset.nu) == [0.4, 0.4]


def test_a_data_frame_carries_units_in_its_column_names_and_takes_units_and_ignore(files):
    pandas = pytest.importorskip("pandas")
    raw = pandas.read_csv(files["raw"])
    frame = data.BagnoldData.from_dataframe(raw, columns=RAW)
    assert frame.notes[0] == "columns left out (not in the schema): 'run'"
    np.testing.assert_allclose(frame.N, data.load(files["si"]).N, rtol=4e-16)
    np.testing.assert_allclose(frame.mu, data.load(files["si"]).mu, rtol=4e-16)
    plain = raw.rename(columns={"d [mm]": "d"})
    in_mm = data.BagnoldData.from_dataframe(plain, columns=RAW, units={"d": "mm"}, ignore=["run"])
    np.testing.assert_array_equal(in_mm.N, frame.N)
    assert problems_of(data.BagnoldData.from_dataframe, plain, columns=RAW, units={"d": "mPa s"}) == [
        "DataFrame, column 'd': the unit 'mPa s' has the dimension [mass] / [length] / [time], not [length]; d is "
        "in m"]


def test_mu_err_in_another_unit_than_mu_is_refused(tmp_path):
    """pint reads mu_err [%] as hundredths of 1, a lab most often as a percent of mu: 3 would be taken as 0.03 beside
    mu = 0.5, where the lab meant 0.015. Only mu and mu_err in one unit are read."""
    rows = "120,0.5,0.6,3\n900,0.3,0.6,2\n"
    # The hint answers the slip each header makes: a relative mu_err [%], or mu_err's unit left out beside mu's.
    for header, problem in (
            ("N,mu,nu,mu_err [%]", "its unit, '%', is not mu's ('none'): give it in mu's (3 % of mu = 0.5 is mu_err "
                                   "= 0.015)"),
            ("N,mu [%],nu,mu_err", "its unit, 'none', is not mu's ('%'): state it (mu_err [%] where it is in mu's "
                                   "unit)")):
        path = write(tmp_path, "lab.csv", f"{header}\n{rows}")
        assert problems_of(data.load, path) == [f"lab.csv, column 'mu_err': {problem}"]
    completed = commands.in_process("fit_bagnold", ["--data", path, "--no-plot", "--out", tmp_path / "out"])
    assert completed.returncode == 2 and "is not mu's" in completed.stderr
    both = data.load(write(tmp_path, "lab.csv", "N,mu [%],nu,mu_err [%]\n120,50,0.6,3\n900,30,0.6,2\n"))
    assert np.array_equal(both.mu, [0.5, 0.3]) and np.array_equal(both.mu_err, [0.03, 0.02])


def test_errors_without_a_unit_beside_stresses_with_one_are_refused(tmp_path):
    """shear_stress [kPa] beside a bare shear_stress_err: a lab means kPa, the schema's rule (no unit: SI) Pa, and
    mu_err would come out a thousand times too small, the fit trusted. Errors with their own unit convert."""
    rows = "120,0.5,0.4,0.2,0.01,0\n900,0.5,0.3,0.2,0.01,0.01\n"
    header = "N,nu,shear_stress [kPa],pressure [kPa],shear_stress_err{},pressure_err{}\n"
    problems = problems_of(data.load, write(tmp_path, "lab.csv", header.format("", "") + rows))
    assert problems == [f"lab.csv, column '{error}': its unit, 'none', is not {value}'s ('kPa'): state it ({error} "
                        f"[kPa] where it is in {value}'s unit)" for value, error in (("shear_stress", "shear_stress_err"),
                                                                                    ("pressure", "pressure_err"))]
    both = data.load(write(tmp_path, "lab.csv", header.format(" [kPa]", " [Pa]") + rows))
    # mu = s/p; the shear stress's error in kPa, the pressure's in Pa (0.01 Pa = 1e-5 kPa).
    assert both.mu_err == pytest.approx([2.0 * 0.01 / 0.4, 1.5 * np.hypot(0.01 / 0.3, 1e-5 / 0.2)], rel=1e-14)


def test_a_header_in_the_iso_form_name_slash_unit_carries_its_unit(tmp_path):
    """ISO 80000-1 writes a column as quantity / unit, 'd / mm': read as d [mm], mapped by --column or not."""
    text = "shear_rate,viscosity,rho_p,my d / mm,mu,nu\n10,1e-3,1000,1.3,0.5,0.6\n20,1e-3,1000,1.3,0.3,0.6\n"
    for path, columns in ((write(tmp_path, "iso.csv", text.replace("my d", "d")), None),
                          (write(tmp_path, "mapped.csv", text), {"d": "my d / mm"})):
        read = data.load(path, columns=columns)
        in_metres = data.load(write(tmp_path, "m.csv", text.replace("my d / mm", "d").replace(",1.3,", ",0.0013,")))
        assert any("d from mm" in note for note in read.notes) and read.N == pytest.approx(in_metres.N, rel=1e-15)
    # Without spaces around it, a slash is the name's: s/p is no column of the schema, and is left out.
    ratio = data.load(write(tmp_path, "ratio.csv", "N,mu,nu,s/p\n120,0.5,0.6,1\n900,0.3,0.6,1\n"))
    assert "columns left out (not in the schema): 's/p'" in ratio.notes


def test_hints_are_shown_past_the_count_of_problems_and_only_where_they_fit(tmp_path):
    hinted = data.DataError([f"problem {k}" for k in range(12)] + ["(a hint)"])
    assert str(hinted).splitlines()[-2:] == ["... and 2 more problems", "(a hint)"]
    # The title-row hint is not for a column the user left out; a duplicate names the way out.
    path = write(tmp_path, "lab.csv", "N,mu,nu,mu_corr\n120,0.5,0.6,0.4\n900,0.3,0.6,0.2\n")
    assert problems_of(data.load, path, ignore="mu") == [
        "lab.csv: missing required column 'mu' (or else the stresses shear_stress and pressure, from which mu = s/p)"]
    assert problems_of(data.load, path, columns={"mu": "mu_corr"}) == [
        "lab.csv: column 'mu' appears more than once (columns 2, 4; a header mapped by --column or columns= beside "
        "one of that name? leave one out: --ignore or ignore=)"]
    # The same header twice: --ignore would leave out both.
    twice = write(tmp_path, "twice.csv", "N,mu,nu,mu_err,mu\n120,0.5,0.6,0.02,1.0\n900,0.3,0.6,0.02,0.6\n")
    assert problems_of(data.load, twice) == [
        "twice.csv: column 'mu' appears more than once (columns 2, 5): rename or delete all but one"]


def test_empty_cells_beyond_the_header_are_nothing_and_a_description_row_or_decimal_commas_are_named(tmp_path):
    clean = data.load(write(tmp_path, "clean.csv", "N;mu;nu;fluid\n120;0,5;0,6;water\n900;0,3;0,6;\n"))
    # An export of a wider range than the table: a separator or two after every row, none after the header.
    for ending in (";;", "; ;\r", ";"):
        rows = "".join(f"{row}{ending}\n" for row in ("120;0,5;0,6;water", "900;0,3;0,6;"))
        wide = data.load(write(tmp_path, "wide.csv", "N;mu;nu;fluid\n" + rows))
        assert (wide.N.tolist(), wide.mu.tolist(), wide.fluid.tolist(), wide.line.tolist()) == (
            clean.N.tolist(), clean.mu.tolist(), clean.fluid.tolist(), clean.line.tolist())
    # A cell beyond the header that holds something is still a problem, located.
    assert problems_of(data.load, write(tmp_path, "long.csv", "N;mu;nu\n120;0,5;0,6;;\n900;0,3;0,6;x\n")) == [
        "long.csv, line 3: 4 cells, but the header names 3 columns"]
    # Decimal commas in a comma-separated file split every number in two.
    problems = problems_of(data.load, write(tmp_path, "commas.csv", "N,mu,nu\n120,0,5,0,6\n900,0,3,0,6\n"))
    assert problems[:2] == ["commas.csv, line 2: 5 cells, but the header names 3 columns",
                            "commas.csv, line 3: 5 cells, but the header names 3 columns"]
    assert problems[-1].startswith("(decimal commas (0,5) in a comma-separated file split every number in two")
    # A second header row of descriptions is read as a units row: the hint names its line.
    problems = problems_of(data.load, write(tmp_path, "described.csv",
                                            "N,mu,nu\nBagnold number,stress ratio,solid fraction\n120,0.5,0.6\n900,0.3,0.6\n"))
    assert problems[0].startswith("described.csv, column 'N': pint cannot read the unit 'Bagnold number'")
    assert problems[-1] == ("(read as a row of units: described.csv, line 2, 'Bagnold number,stress ratio,solid "
                            "fraction'; a row of descriptions? start it with '#')")


def test_a_spreadsheet_column_under_percent_that_holds_fractions_gives_no_result_to_trust(tmp_path):
    """A cell formatted as percent holds its fraction (37.5 % is 0.375): under nu [%] it reads as 0.375 %."""
    openpyxl = pytest.importorskip("openpyxl")
    N = np.geomspace(100.0, 1e5, 8)
    mu = np.asarray(granjax.mu(N, 0.93, 6.0, 0.5))
    for header, stored, trusted in (("nu [%]", 0.5, False), ("nu [% v/v]", 0.5, False), ("nu [percent]", 0.5, False),
                                    ("nu [%]", 50.0, True), ("nu", 0.5, True)):
        book = openpyxl.Workbook()
        book.active.append(["N", "mu", header, "mu_err"])
        for n, m in zip(N, mu):
            book.active.append([float(n), float(m), stored, 0.02])
            book.active.cell(book.active.max_row, 3).number_format = "0.0%"
        book.save(tmp_path / "lab.xlsx")
        dataset = data.load(tmp_path / "lab.xlsx")
        assert bool(dataset.doubts) is not trusted, (header, stored)
        if not trusted:
            assert dataset.doubts[0].endswith("is it a fraction, not %? (a spreadsheet's cell formatted as percent "
                                              "holds its fraction: if so, drop its unit)")
            with pytest.warns(RuntimeWarning, match="no result to trust"):
                result = fit.fit(dataset)
            assert result.located and not result.trusted and "a spreadsheet's column under [%]" in result.cause
    # In a text file the % is what the lab wrote: stated.
    text = write(tmp_path, "lab.csv", "N,mu,nu [%]\n120,0.5,0.5\n900,0.3,0.5\n")
    assert data.load(text).warnings and not data.load(text).doubts


def test_a_mass_fraction_is_refused_as_nu_and_a_unit_written_out_is_read(tmp_path):
    rows = "\n".join(f"{n},{m},0.375,0.02" for n, m in ((120, 0.5), (900, 0.3)))
    for unit in ("% w/w", "wt%", "g/g", "kg/kg", "% m/m", "mass %"):
        [problem] = problems_of(data.load, write(tmp_path, "ww.csv", f"N,mu,nu [{unit}],mu_err\n{rows}\n"))
        assert problem == (f"ww.csv, column 'nu': {unit!r} is a mass fraction, and nu the solids' volume fraction: "
                           "convert it by the densities, nu = (w/rho_p) / (w/rho_p + (1 - w)/rho_fluid)")
    assert data.load(write(tmp_path, "vv.csv", f"N,mu,nu [% v/v],mu_err\n{rows}\n")).nu.tolist() == [0.00375] * 2
    # DIN 1313's 'Viskosität in mPa s', 'viscosity/mPa s' and 'viscosity, mPa s': the unit is read where it has the
    # column's dimension, mapped or not; anything else stays a name.
    flow = "1,20.0,2500,1.3,0.5,0.5\n2,200.0,2500,1.3,0.5,0.3\n"
    reference = data.load(write(tmp_path, "si.csv", "viscosity [mPa s],shear_rate [1/s],rho_p,d [mm],nu,mu\n" + flow))
    for header, columns in (("Viskosität in mPa s", {"viscosity": "Viskosität in mPa s"}), ("viscosity/mPa s", None),
                            ('"viscosity, mPa s"', None), ("viscosity in mPa s", None)):
        read = data.load(write(tmp_path, "din.csv", f"{header},shear_rate/s^-1,rho_p,d in mm,nu,mu\n" + flow),
                         columns=columns)
        assert read.N.tolist() == reference.N.tolist(), header
    ratio = data.load(write(tmp_path, "ratio.csv", "N,mu,nu,d/D,s/p\n120,0.5,0.6,3,1\n900,0.3,0.6,3,1\n"))
    assert ratio.notes == ("columns left out (not in the schema): 'd/D', 's/p'",)


def test_integers_with_thousands_separators_are_refused_and_labels_read_as_one_text(tmp_path):
    # In a file separated by semicolons, 2.000 is two thousand or two: only another number says which.
    header = "N;mu;nu\n"
    [problem] = problems_of(data.load, write(tmp_path, "de.csv", header + "120;1;1\n2.000;1;1\n"))
    assert problem == ("de.csv, line 3: '2.000' has a thousands separator or a decimal point, and no other number says "
                       "which: write 2000 for a thousands separator, or 2.0000 for a decimal point")
    assert data.load(write(tmp_path, "points.csv", header + "120;0.5;0.6\n2.000;0.3;0.6\n")).N.tolist() == [120, 2]
    assert "(line 3, column 'N': '2.000')" in problems_of(data.load, write(tmp_path, "commas.csv",
                                                                         header + "120;0,5;0,6\n2.000;0,3;0,6\n"))[0]
    assert data.load(write(tmp_path, "plain.csv", "N,mu,nu\n120,1,0.6\n2.000,1,0.6\n")).N.tolist() == [120, 2]
    # macOS's decomposed umlaut and a no-break space are the same label as the composed and the plain space.
    lab = write(tmp_path, "labels.csv", "N,mu,nu,fluid\n120,0.5,0.6,Glycerin-O\u0308l\n900,0.3,0.6,Glycerin-\u00d6l\n"
                                         "200,0.4,0.6,Glycerin\u00a060 %\n300,0.4,0.6,Glycerin  60 %\n")
    assert data.load(lab).fluid.tolist() == ["Glycerin-\u00d6l"] * 2 + ["Glycerin 60 %"] * 2
    arrays = data.BagnoldData.from_arrays(N=[120, 900], mu=[0.5, 0.3], nu=0.6, fluid=["a\u00a0b", " a b "])
    assert arrays.fluid.tolist() == ["a b", "a b"]
    # A tab-separated header whose cell holds a comma: the separator is the one that names the columns.
    read = data.load(write(tmp_path, "lab.tsv", "N\tmu\tnu\tTemperature, \u00b0C\n120\t0.5\t0.6\t21\n900\t0.3\t0.6\t21\n"))
    assert read.mu.tolist() == [0.5, 0.3] and read.notes == ("columns left out (not in the schema): 'Temperature, \u00b0C'",)


def test_volume_percents_a_minus_sign_a_header_again_and_a_left_out_column_beside_a_missing_one(tmp_path):
    rows = "\n".join(f"{n},{m},37.5,0.02" for n, m in ((120, 0.5), (900, 0.3)))
    for unit in ("vol%", "Vol.-%", "% vol", "volume %", "pct", "% v/v"):
        assert data.load(write(tmp_path, "vol.csv", f"N,mu,nu [{unit}],mu_err\n{rows}\n")).nu.tolist() == [0.375] * 2
    # Typesetting's minus sign (U+2212), as word processors write an exponent: the same number as '-'.
    minus = data.load(write(tmp_path, "minus.csv", "N,mu,nu,mu_err\n120,0.5,0.6,2e\u22122\n900,0.3,0.6,2e-2\n"))
    assert minus.mu_err.tolist() == [0.02, 0.02]
    # Runs written one after another, each with its header (and units row): one error, at the second header.
    [problem] = problems_of(data.load, write(tmp_path, "runs.csv", "N,mu,nu\n-,-,-\n120,0.5,0.6\n  N,mu,nu \n-,-,-\n"
                                                                     "900,0.3,0.6\n"))
    assert problem == ("runs.csv, line 4: the header again (runs one after another, each with its header?): keep the "
                       "first; start the others, and their rows of units, with '#'")
    assert data.load(write(tmp_path, "runs.csv", "N,mu,nu\n120,0.5,0.6\n# N,mu,nu\n900,0.3,0.6\n")).N.tolist() == [
        120, 900]
    # nu under a header of the lab's own: the missing column's error names the columns left out.
    problems = problems_of(data.load, write(tmp_path, "phi.csv", "N,\u03a6 [%],mu\n120,37.5,0.5\n900,37.5,0.3\n"))
    assert problems[:2] == ["phi.csv: missing required column 'nu'",
                            "(columns left out (not in the schema): '\u03a6 [%]': is one the missing column? map it: "
                            "--column NAME=HEADER, or columns={NAME: HEADER})"]
    assert data.load(tmp_path / "phi.csv", columns={"nu": "\u03a6 [%]"}).nu.tolist() == [0.375] * 2
