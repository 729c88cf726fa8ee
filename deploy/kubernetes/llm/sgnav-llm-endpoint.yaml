# Points every sgnav node's LLM pool at the vLLM Service (SGNAV__LLM__ENDPOINTS is the
# environment form of [[llm.endpoints]]). `model` is the name vLLM serves it under
# (--served-model-name in vllm.yaml); vLLM takes the json_schema dialect.
# max_concurrent counts per sgnav node: three nodes send up to 24 requests at once.
# Sessions use the LLM when created with "options": {"reasoner": "llm"}; the others, and
# every question the LLM does not answer in time, get the embedded reasoner.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: sgnav
spec:
  template:
    spec:
      containers:
        - name: sgnav
          env:
            - name: SGNAV__LLM__ENDPOINTS
              value: '[{name="vllm", base_url="http://sgnav-llm:8000/v1", model="Qwen2.5-7B-Instruct", dialect="json_schema", max_concurrent=8}]'
