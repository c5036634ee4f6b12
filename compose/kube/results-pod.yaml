---
apiVersion: "v1"
kind: "Pod"
metadata:
  name: "zswarm-kube100-results"
  labels:
    "app.kubernetes.io/name": "zswarm"
    "app.kubernetes.io/instance": "kube100"
    "app.kubernetes.io/version": "0.1.0"
    "app.kubernetes.io/part-of": "zswarm"
    "app.kubernetes.io/managed-by": "zswarm-kube"
    "zswarm/run": "kube100"
    "app.kubernetes.io/component": "results"
spec:
  restartPolicy: "Never"
  serviceAccountName: "zswarm-kube100"
  automountServiceAccountToken: false
  securityContext:
    runAsNonRoot: true
    runAsUser: 10001
    runAsGroup: 10001
    fsGroup: 10001
    seccompProfile:
      type: "RuntimeDefault"
  activeDeadlineSeconds: 3600
  containers:
    - name: "results"
      image: "zswarm-report:latest"
      imagePullPolicy: "IfNotPresent"
      command:
        - "sleep"
        - "3600"
      securityContext:
        allowPrivilegeEscalation: false
        capabilities:
          drop:
            - "ALL"
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
      volumeMounts:
        - name: "runs"
          mountPath: "/runs"
          readOnly: true
      resources:
        requests:
          cpu: "10m"
          memory: "16Mi"
        limits:
          memory: "128Mi"
  volumes:
    - name: "runs"
      persistentVolumeClaim:
        claimName: "zswarm-kube100-runs"
