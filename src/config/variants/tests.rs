use super::*;

#[test]
fn assignments_parse_and_reject() {
    let o = ParamOverrides::parse_assignments("masspole=0.15, length=0.55").unwrap();
    assert_eq!(
        (o.get("masspole"), o.get("length")),
        (Some(0.15), Some(0.55))
    );
    let err = ParamOverrides::parse_assignments("maspole=1").unwrap_err();
    assert!(err.contains("did you mean `masspole`"), "{err}");
    for (text, expect) in [
        ("length=abc", "not a number"),
        ("masspole=0.1,masspole=0.2", "masspole is given twice"),
        ("masspole=0.1,,length=0.5", "empty item"),
        ("masspole=0.1,", "empty item"),
        ("", "empty"),
        ("integrator=rk4", "not one of"),
    ] {
        let err = ParamOverrides::parse_assignments(text).unwrap_err();
        assert!(err.contains(expect), "{text}: {err}");
    }
    let o =
        ParamOverrides::parse_assignments("integrator=semi-implicit-euler,max_steps=500").unwrap();
    let json = serde_json::to_string(&o).unwrap();
    assert_eq!(
        json,
        r#"{"integrator":"semi-implicit-euler","max_steps":500}"#
    );
    assert_eq!(serde_json::from_str::<ParamOverrides>(&json).unwrap(), o);
}
