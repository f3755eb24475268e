import pytest

from rgs_train import CLASSES
from rgs_train.labels import LabelError, coralnet_class, hard_coral_codes, moorea_class


def test_class_order():
    assert CLASSES == ("no_deploy", "coral", "deploy")


@pytest.mark.parametrize("code,cls", [
    ("Porit", "coral"), ("Monti", "coral"), ("Fung", "coral"), ("Pocill", "coral"),
    ("CCA", "deploy"), ("Sand", "no_deploy"), ("Macro", "no_deploy"), ("Turf", "no_deploy"),
    (" Sand ", "no_deploy"), ("Off", None), ("Soft", None), ("Mille", None), ("Acrop", None),
])
def test_moorea_mapping(code, cls):
    assert moorea_class(code) == cls


def test_hard_coral_from_labelset(tmp_path):
    f = tmp_path / "labelset.csv"
    f.write_text(",Label_ID,Label_URL,Name,Short_Code,Functional_Group\n"
                 "0,59,u,Acropora,Acrop,Hard coral\n1,79,u,Millepora,Mille,Other Invertebrates\n"
                 "2,84,u,Sand,Sand,Soft Substrate\n")
    hard = hard_coral_codes(f)
    assert hard == {"Acrop"}
    assert moorea_class("Acrop", hard) == "coral"
    assert moorea_class("Mille", hard) is None


def test_labelset_missing_column(tmp_path):
    f = tmp_path / "labelset.csv"
    f.write_text("Name,Code\nA,B\n")
    with pytest.raises(LabelError, match="Short_Code"):
        hard_coral_codes(f)


def test_coralnet_mapping():
    assert coralnet_class("Coral") == "coral"
    assert coralnet_class("DVR") == "no_deploy"
    assert coralnet_class("NotCoral") is None
    assert coralnet_class("SclBar") is None
    with pytest.raises(LabelError, match="Rubble"):
        coralnet_class("Rubble")


def test_real_labelset(data_root):
    hard = hard_coral_codes(data_root / "moorea-mcr-lter" / "labelset.csv")
    assert {"Porit", "Monti", "Fung", "Pocill", "Acrop"} <= hard
    assert "CCA" not in hard and "Sand" not in hard
