"""As-designed models of the example buildings, federated as a Revit project exports them (issue 13): an
architectural and an electrical IFC2X3 file, with the truth of what a Scan-vs-BIM check should report."""

from examples.design.built import built_detections
from examples.design.federated import write_federated_design
from examples.design.frame import SiteFrame
from examples.design.large import write_large_federation
from examples.design.truth import FederatedTruth, read_truth

__all__ = ["FederatedTruth", "SiteFrame", "built_detections", "read_truth", "write_federated_design",
           "write_large_federation"]
